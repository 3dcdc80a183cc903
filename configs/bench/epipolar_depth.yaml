version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: epipolar_depth}
