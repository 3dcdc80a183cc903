# The depth oracle with the GTSAM-smoothed visual odometry instead of ground-truth poses: the
# difference to `oracle` isolates the odometry's effect on the grids.
version: 1
odometry: {sources: [{kind: vo}]}
cues:
  - {cue: depth_oracle, params: {stride: 6}}
