version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {name: box_model}
