version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {name: flow_discontinuity}
