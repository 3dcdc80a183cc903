# Multi-baseline keyframe sweep over horizontal planes with per-cell height filters (issue 12),
# ground-truth (SLAM) poses, the cue alone (both layers).
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: multibaseline_sweep}
