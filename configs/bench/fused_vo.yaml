# configs/default.yaml's cues (the same list, weights and parameters: multibaseline_sweep carries the drop-off
# layer since 2026-12-15) with the GTSAM-smoothed visual odometry (kind: vo) forced instead of ground-truth poses.
# The difference to the default's row isolates the odometry's effect. tests/bench/test_bench_configs.py keeps the
# cue list equal to the default's. (The odometry block belongs to the VO work, the cue list mirrors the default.)
# Session 6: min_epipolar_gradient 0.25 + hazard_mode_share 0.5, as configs/default.yaml (chosen on train 39).
# Session 7: texture_reference_grey 64 (the texture threshold scales with the light), as configs/default.yaml
# (chosen on train; BENCHMARKS.md "Recall at range, 1280x720 and dim, session 7").
# Session 7: lip_guard_rows 7, as configs/default.yaml (chosen on train 39; BENCHMARKS.md "Curb recall, session 7").
# Session 8: evidence.confirm_pool_* (edge evidence pooled across cells at range), as configs/default.yaml (chosen on
# train 39 with ground-truth poses; BENCHMARKS.md "Drop-off recall at range, session 8").
# Session 8: band_q_step 1.0 (band planes filled up to the camera, evaluated only on the rows holding a band pixel)
# with surfaces.near_camera_clearance 0.25, as configs/default.yaml (chosen on train; BENCHMARKS.md
# "Overhang band planes, session 8"): train overhang R / P 0.051 / 0.709 -> 0.077 / 0.770 (8 overhang scenes),
# train 39 drop R / P / FA 0.719 / 0.970 / 0.146 % -> 0.719 / 0.972 / 0.143 %.
version: 1
odometry: {sources: [{kind: vo}]}
cues:
  - cue: multibaseline_sweep
    weight: {dropoff: 1.0, overhang: 1.0}
    params: {band_q_step: 1.0, min_epipolar_gradient: 0.25, texture_reference_grey: 64.0, evidence: {confirm_pool_sweeps: 4, confirm_pool_min_range: 3.0, confirm_pool_height_tol: 0.05, confirm_pool_uncontradicted: true, confirm_pool_n: 2, hazard_mode_share: 0.5, lip_guard_rows: 7, band_footprint_sigma: 0.2, surfaces: {band_blob_cell: 0.1, min_band_width: 0.6, floor_below_share: 0.3, floor_below_gap: 0.6, floor_below_occluded: true, near_camera_clearance: 0.25}}}
  - {cue: plane_sweep, enabled: false, weight: {dropoff: 1.0, overhang: 0.0}}
  - {cue: epipolar_depth, enabled: false, weight: {dropoff: 0.0, overhang: 0.0}}
  - {cue: expected_flow, enabled: false, weight: {dropoff: 0.3, overhang: 0.0}}
  - {cue: flow_discontinuity, weight: {dropoff: 0.5, overhang: 1.0}}
  - {cue: box_model, enabled: false, params: {every_n_frames: 15}}
  - {cue: depth_oracle, enabled: false}
  - cue: cnn_depth
    enabled: false
    params: {every_n_frames: 6, stride: 4, model: {path: null, kind: inverse_relative, input_size: [256, 256]}}
