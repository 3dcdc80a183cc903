# configs/default.yaml's cue set (box_model off, as there) with multibaseline_sweep in place of plane_sweep, ground-truth
# (SLAM) poses; same weights (the sweep carries the drop-off layer, overhang from the flow
# discontinuity only).
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: multibaseline_sweep, weight: {dropoff: 1.0, overhang: 0.0}}
  - {cue: epipolar_depth, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: expected_flow, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: flow_discontinuity, weight: {dropoff: 0.5, overhang: 1.0}}
