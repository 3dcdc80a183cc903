# Plane sweep (dense) + the sparse motion cues, ground-truth (SLAM) poses. The sweep carries the
# drop-off layer; the sparse cues add weight-reduced evidence (their per-feature errors repeat).
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {name: plane_sweep, weight: {dropoff: 1.0, overhang: 1.0}}
  - {name: epipolar_depth, weight: {dropoff: 0.3, overhang: 0.2}}
  - {name: expected_flow, weight: {dropoff: 0.3, overhang: 0.2}}
