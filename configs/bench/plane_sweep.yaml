# Dense plane-sweep stereo over horizontal planes, ground-truth (SLAM) poses, the cue alone.
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {cue: plane_sweep}
