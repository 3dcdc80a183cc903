version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: box_model}
