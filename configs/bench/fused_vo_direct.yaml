# configs/bench/fused_vo.yaml with the VO's direct photometric floor alignment on (odometry.direct, session 5):
# frames whose floor features give no fit are measured by aligning the floor band's pixels (bootstrap: also before
# the motion prior knows the speed), and an anchor whose corners give no fit is aligned directly.
# Train (14 scenes of the session-4 VO set): drop F1 0.565 against fused_vo's 0.510 (GT poses 0.788), false alarms
# 0.51 % against 0.13 %, and 317 lethal drop-off cells on the real RealSense lab floor (fused_vo: 0): not the default.
# Figures and commands: BENCHMARKS.md "Visual odometry, session 5". The backward check with its calibrated pitch sigma
# (direct.forward_backward) and a pitch-sigma floor (direct.min_sigma_pitch) did not make it safe (train F1 0.480 /
# 0.517, false alarms 2.63 / 1.52 %): "Visual odometry round 2, session 5". Those figures were measured with session 5's
# cue list; since session 6 the cues block is fused_vo.yaml's (tests/bench/test_bench_configs.py keeps them equal).
# Session 8: band_q_step 1.0 (band planes filled up to the camera, evaluated only on the rows holding a band pixel)
# with surfaces.near_camera_clearance 0.25, as configs/default.yaml (chosen on train; BENCHMARKS.md
# "Overhang band planes, session 8"): train overhang R / P 0.051 / 0.709 -> 0.077 / 0.770 (8 overhang scenes),
# train 39 drop R / P / FA 0.719 / 0.970 / 0.146 % -> 0.719 / 0.972 / 0.143 %.
version: 1
odometry: {sources: [{kind: vo, direct: {enabled: true, bootstrap: true, anchor: true}}]}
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
