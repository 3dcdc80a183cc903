version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: expected_flow}
