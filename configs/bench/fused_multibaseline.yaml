# configs/default.yaml (box_model off), ground-truth (SLAM) poses: multibaseline_sweep carries the drop-off layer (it replaced
# plane_sweep in the default, chosen on train; configs/bench/fused.yaml keeps the plane_sweep version).
# The sweep carries the drop-off layer; overhang from the flow discontinuity (1.0) and the sweep (1.0, with its
# blob tests since session 5; configs/bench/fused_sweep_overhang.yaml has session 4's version at 0.5); epipolar_depth is
# off (its drop-off evidence made the false alarms; chosen on train, BENCHMARKS.md
# "Multibaseline drop-off, session 3"). Since session 5 the sweep drops below-floor readings whose ray meets a
# solid face first (evidence.face_min_height 0.1, the code default; chosen on train 39: drop-off false alarms
# 0.37 -> 0.19 %, R 0.645 -> 0.644; BENCHMARKS.md "Ramp-room false alarms, session 5").
# Session 6: the relaxed band footprint limit (0.2 m) with footprint-grid blobs and the floor-beneath gap and
# occlusion tests (configs/default.yaml; BENCHMARKS.md "Overhang, session 6").
# Since session 6 (code defaults, chosen on train 39; BENCHMARKS.md "Drop-off recall, session 6") it also drops
# below-floor readings whose underground ray stretch holds the floor read farther in the image
# (evidence.floor_beyond_share 0.5) and counts a single-sweep below-floor cell with >= 3 confirmed below-floor
# neighbours as confirmed (evidence.confirm_neighbours 3): drop R 0.644 -> 0.653, P 0.987 -> 0.989, drop-off
# false alarms 0.19 -> 0.08 %; the other 24 train scenes R 0.672 -> 0.686, false alarms 0.22 -> 0.13 %.
# Session 6: min_epipolar_gradient 0.25 + hazard_mode_share 0.5, as configs/default.yaml (chosen on train 39).
# Session 7: texture_reference_grey 64 (the texture threshold scales with the light), as configs/default.yaml
# (chosen on train; BENCHMARKS.md "Recall at range, 1280x720 and dim, session 7").
# Session 7: lip_guard_rows 7, as configs/default.yaml (chosen on train 39; BENCHMARKS.md "Curb recall, session 7").
# Session 8: evidence.confirm_pool_* (edge evidence pooled across cells at range), as configs/default.yaml (chosen on
# train 39; BENCHMARKS.md "Drop-off recall at range, session 8").
# Session 8: band_q_step 1.0 (band planes filled up to the camera, evaluated only on the rows holding a band pixel)
# with surfaces.near_camera_clearance 0.25, as configs/default.yaml (chosen on train; BENCHMARKS.md
# "Overhang band planes, session 8"): train overhang R / P 0.051 / 0.709 -> 0.077 / 0.770 (8 overhang scenes),
# train 39 drop R / P / FA 0.719 / 0.970 / 0.146 % -> 0.719 / 0.972 / 0.143 %.
version: 1
odometry: {sources: [{kind: external}]}
cues:
  - cue: multibaseline_sweep
    weight: {dropoff: 1.0, overhang: 1.0}
    params: {band_q_step: 1.0, min_epipolar_gradient: 0.25, texture_reference_grey: 64.0, evidence: {confirm_pool_sweeps: 4, confirm_pool_min_range: 3.0, confirm_pool_height_tol: 0.05, confirm_pool_uncontradicted: true, confirm_pool_n: 2, hazard_mode_share: 0.5, lip_guard_rows: 7, band_footprint_sigma: 0.2, surfaces: {band_blob_cell: 0.1, min_band_width: 0.6, floor_below_share: 0.3, floor_below_gap: 0.6, floor_below_occluded: true, near_camera_clearance: 0.25}}}
  - {cue: expected_flow, enabled: false, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: flow_discontinuity, weight: {dropoff: 0.5, overhang: 1.0}}
