# All cues, with the GTSAM-smoothed visual odometry instead of ground-truth poses.
version: 1
odometry: {sources: [{kind: vo}]}
cues:
  - {name: box_model, weight: {dropoff: 0.3, overhang: 0.0}}
  - {name: flow_discontinuity, weight: {dropoff: 0.3, overhang: 0.3}}
  - {name: expected_flow}
  - {name: epipolar_depth}
