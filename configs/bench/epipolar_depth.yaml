version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {name: epipolar_depth}
