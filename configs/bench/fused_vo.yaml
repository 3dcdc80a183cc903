# The default cues (configs/default.yaml = configs/bench/fused_multibaseline.yaml: multibaseline_sweep carries
# the drop-off layer) with the GTSAM-smoothed visual odometry (kind: vo) forced instead of ground-truth poses:
# the difference to `fused_multibaseline` is the odometry's effect on the default pipeline.
version: 1
odometry: {sources: [{kind: vo}]}
cues:
  - {cue: multibaseline_sweep, weight: {dropoff: 1.0, overhang: 0.0}}
  - {cue: epipolar_depth, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: expected_flow, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: flow_discontinuity, weight: {dropoff: 0.5, overhang: 1.0}}
