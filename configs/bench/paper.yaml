# The first paper's own system: flow discontinuity + image-space hypothesis grid warped by the
# Harris/SIFT + RANSAC similarity transform (its odometry), nothing else.
# Cue settings = the paper's pipeline (docs/CUES.md): flow magnitude (no motion model), nearest-
# neighbour spreading, no confidence mask, every LK grid point kept (no texture / eigenvalue test).
# overhang_llr is pinned to the value the cue had when it was written, so tuning the improved
# defaults (configs/bench/flow_discontinuity.yaml) does not move this baseline.
version: 1
grid: {mode: image}
odometry: {sources: [{kind: image_transform, detector: sift}]}
cues:
  - cue: flow_discontinuity
    params: {spreading: nearest, confidence_mask: false, use_motion: false, min_texture: 0, lk_min_eig: 0,
             overhang_llr: 1.0}
