# The first paper's own system: flow discontinuity + image-space hypothesis grid warped by the
# Harris/SIFT + RANSAC similarity transform (its odometry), nothing else.
version: 1
grid: {mode: image}
odometry: {sources: [{kind: image_transform, detector: sift}]}
cues:
  - {name: flow_discontinuity}
