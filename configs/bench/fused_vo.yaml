# Every monocular cue, visual odometry (GTSAM-smoothed, kind: vo) instead of ground-truth poses; the cue set and weights of
# configs/bench/fused.yaml (plane_sweep: the default before 2026-12-15; no VO run of the multibaseline default yet).
# The dense plane sweep carries the drop-off layer; the sparse motion cues and the flow
# discontinuity add weight-reduced evidence (their per-feature errors repeat frame after frame);
# the box model is off, as in configs/default.yaml (its calibrated grid evidence is zero).
# Overhang comes from the flow discontinuity alone: on the standard suite the 3D cues' overhang
# evidence was mostly false (precision 0.12-0.31) and cancelled the flow cue's (0.72).
version: 1
odometry: {sources: [{kind: vo}]}
cues:
  - {cue: plane_sweep, weight: {dropoff: 1.0, overhang: 0.0}}
  - {cue: epipolar_depth, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: expected_flow, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: flow_discontinuity, weight: {dropoff: 0.5, overhang: 1.0}}
