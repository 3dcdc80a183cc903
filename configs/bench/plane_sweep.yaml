# Dense plane-sweep stereo over horizontal planes, ground-truth (SLAM) poses, the cue alone.
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - {name: plane_sweep}
