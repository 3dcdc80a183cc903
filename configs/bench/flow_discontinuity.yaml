version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: flow_discontinuity}
