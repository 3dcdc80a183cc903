# Upper bound: ground-truth depth through the shared point sensor model, ground-truth poses.
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: depth_oracle, params: {stride: 6}}
