version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {name: expected_flow}
