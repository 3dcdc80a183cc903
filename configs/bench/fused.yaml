# All image and motion cues, ground-truth (SLAM) poses.
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {name: box_model, weight: {dropoff: 0.3, overhang: 0.0}}
  - {name: flow_discontinuity, weight: {dropoff: 0.3, overhang: 0.3}}
  - {name: expected_flow}
  - {name: epipolar_depth}
