# monohazard default configuration (version 1). Every field is documented in
# monohazard/config.py and `monohazard cues` lists each cue's parameters.
version: 1

input:                       # how INPUT is read; each field is overridden by its `monohazard run` flag
  format: null               # detected: folder, ros1 (.bag), ros2 (.db3/.mcap), video, euroc, kitti
  image_topic: null          # bags: null = the only Image/CompressedImage topic
  odometry: auto             # external poses: auto | topic (nav_msgs/Odometry) | tf (odom_frame -> base_frame) | none
  base_frame: base_link
  odom_frame: odom

camera:
  camera_info: auto          # the input folder's camera_info.yaml; or a path; or inline fx/fy/cx/cy/width/height

mounting:
  auto: true                 # the input folder's mounting.yaml when present, else the values below
  height: 1.0                # m, optical centre above the floor
  pitch_deg: 0.0             # downward tilt

grid:
  mode: odom                 # odom (rolling metric grid) | image (the paper's image-space grid)
  resolution: 0.05           # m
  size: 12.0                 # m, window side
  clamp_min: -2.0            # OctoMap's clamping
  clamp_max: 3.5
  decay: 0.02
  smoothing_sigma: 0.7       # cells
  lethal_probability: 0.8
  free_probability: 0.45     # free only at p <= 0.45 (log-odds -0.2); observed cells in (0.45, 0.5] are unknown
  free_margin: 0.1           # m; free within this of a lethal cell of the same layer is published unknown (docs/SAFETY.md 11)
  min_viewpoint_change: 0.01 # m; a frame that moved less (and turned < min_viewpoint_turn_deg) adds no evidence
  min_viewpoint_turn_deg: 0.5

hazard:
  band_min: 0.05             # m above the floor: overhang height band
  band_max: 1.6
  max_range: 4.0             # m

odometry:
  sources:                   # fallback order
    - kind: external         # poses the robot already has (groundtruth.txt, a bag's odometry or tf)
    - kind: vo               # GTSAM visual odometry when the input has no poses (or they have a gap)
  max_speed: 3.0             # m/s; faster steps are rejected as pose jumps, 10 in a row stop the run (car: 15)

cues:                        # every monocular cue but box_model on (docs/CUES.md); weights per cue and class
  # Overhang weights: the flow discontinuity's (1.0) and, since session 5, the sweep's (1.0) with its two blob
  # tests (cues/sweep_surfaces.py, docs/CUES.md "Overhang blob tests"): band readings count only in image blobs
  # >= 0.6 m wide across the view (min_band_width; stools, single chairs are narrower) of which >= 30 % have a
  # floor reading below them in their column (floor_below_share: free floor seen beneath; the session-4 café
  # false alarms were the end wall 1.3-1.8 m ahead, filling the view's bottom). Chosen on train (17 scenes) +
  # the standard suite's cafe_1, cafe_2, open_1 (BENCHMARKS.md "Overhang, session 5"): overhang R / P
  # 0.003 / 0.06 -> 0.039 / 0.58, overhang false alarms 0.08 -> 0.03 % (cafes 0.02 / 0.50 / 0.00 ->
  # 0.01 / 0.17 / 0.00 %), drop-off figures unchanged; standard suite: overhang 0.11 / 0.72 -> 0.08 / 0.72
  # (its two tables lose), false alarms 0.17 -> 0.06 %; session 4's version without the blob tests (0.5):
  # 1.6-2.2 % in the cafes (configs/bench/fused_sweep_overhang.yaml keeps it).
  # Since session 6 (BENCHMARKS.md "Overhang, session 6"; chosen on train: 8 overhang scenes + 1013 + 22
  # hazard-free rooms, standard tables / cafes as the second check): band readings up to a footprint sigma of
  # 0.2 m (band_footprint_sigma; the face test keeps 0.1), blobs on a 0.1 m footprint grid, and the floor
  # seen beneath a reading only the relaxed limit admits must lie 0.6 m beyond it and not behind a low face
  # (floor_below_gap, floor_below_occluded: an end wall's foot read as floor 0.4-0.5 m beyond it is not).
  # Train overhang R / P 0.043 / 0.630 -> 0.048 / 0.632, overhang false alarms 0.00 % -> 0.00 %, drop-off
  # identical (S1); standard table_1 / table_2 R 0.18 / 0.17 -> 0.41 / 0.70, cafes unchanged (0.01 / 0.17 / 0.00 %).
  # Drop-off texture, since session 6 (BENCHMARKS.md "Coordinator, session 6"; chosen on train 39, standard as
  # the second check): min_epipolar_gradient 0.25 (code default 0.5) with the competing hazard mode
  # (evidence.hazard_mode_share 0.5), on top of the floor-beyond test that made room for it: train 39 drop R / P
  # 0.653 / 0.989 -> 0.699 / 0.974, drop-off false alarms 0.08 -> 0.15 % (<= 0.2 %); train_fps R 0.55-0.58 ->
  # 0.62-0.64 (spread 0.03 -> 0.02); standard 0.93 / 0.98 -> 0.95 / 0.97, false alarms 0.06 % both. Precision
  # falls by the upper-floor cells 0-0.1 m before a lip (the fattened-floor fill), not in hazard-free rooms.
  # Since session 7 (BENCHMARKS.md "Recall at range, 1280x720 and dim, session 7"; chosen on train, standard as
  # the second check): the texture threshold scales with the work region's mean grey level g,
  # 0.25 x clip(g / 64, 0.6, 1) (texture_reference_grey 64; a dim room's texture has a proportionally smaller
  # gradient): train 39 drop R / P 0.699 / 0.974 -> 0.702 / 0.972, false alarms 0.15 -> 0.14 %; other 24 train
  # scenes R 0.737 -> 0.745, P 0.981 both, false alarms 0.15 % both; dim noise-free 1004 0.50 -> 0.69, 1036
  # 0.71 -> 0.79; standard unchanged (lit rooms keep 0.25).
  # Lip guard 7 work rows (evidence.lip_guard_rows, code default 5), since session 7 (BENCHMARKS.md "Curb recall,
  # session 7"; chosen on train 39, standard as the second check): the floor fattens 6-8 rows past a curb's lip in a
  # third of the columns, and a 5-row guard kept the bottom rows' floor readings in the cells right past the edge.
  # Train 39 drop R / P 0.699 / 0.974 -> 0.715 / 0.972, drop-off false alarms 0.15 % both (curbs 0.414 -> 0.441);
  # standard R 0.95 both, false alarms 0.06 -> 0.09 % (cafe_1 0.008 -> 0.068 %), ledges P 0.96 -> 0.95.
  # Edge evidence pooled across cells, since session 8 (evidence.confirm_pool_*, code default off; BENCHMARKS.md
  # "Drop-off recall at range, session 8"; chosen on train 39, train_fps and standard as the second checks): a
  # single-sweep below-floor cell read only from >= 3 m, never contradicted, whose 3 x 3 neighbours of the same
  # height (0.05 m) got below-floor readings from >= 4 distinct sweeps counts as 2 updates of 3 (a confident reading
  # only reaches lethal). Train 39 drop R / P 0.7192 / 0.96975 -> 0.7219 / 0.96972, false alarms 0.146 % both (same
  # cells); train_fps unchanged (0.64 / 0.65 / 0.65); standard R 0.9475 -> 0.9477, false alarms 0.09 % both.
  - cue: multibaseline_sweep  # keyframes by baseline, multi-baseline plane sweep, per-cell height filters: carries
    weight: {dropoff: 1.0, overhang: 1.0}  # the drop-off layer (chosen on train + standard, BENCHMARKS.md; planes to
    # -1.3 m and dim-texture thresholds are the cue's code defaults since session 3 round 2, chosen on train;
    # session 4: the fattened-floor fill over featureless lower levels and edge_fill 1.2 m, chosen on train)
    # session 8: band_q_step 1.0 + surfaces.near_camera_clearance 0.25 (band planes filled up to the camera; chosen on
    # train, BENCHMARKS.md "Overhang band planes, session 8"): train overhang R / P 0.051 / 0.709 -> 0.077 / 0.770,
    # train 39 drop R / P / FA 0.719 / 0.970 / 0.146 % -> 0.719 / 0.972 / 0.143 %; ~+0.8-1.1 ms/frame CPU on standard
    params: {band_q_step: 1.0, min_epipolar_gradient: 0.25, texture_reference_grey: 64.0, evidence: {confirm_pool_sweeps: 4, confirm_pool_min_range: 3.0, confirm_pool_height_tol: 0.05, confirm_pool_uncontradicted: true, confirm_pool_n: 2, hazard_mode_share: 0.5, lip_guard_rows: 7, band_footprint_sigma: 0.2, surfaces: {band_blob_cell: 0.1, min_band_width: 0.6, floor_below_share: 0.3, floor_below_gap: 0.6, floor_below_occluded: true, near_camera_clearance: 0.25}}}  # drop-off texture, overhang tests (above)
  - cue: plane_sweep        # the single-pair dense sweep it replaced (train: worse on every drop-off figure)
    enabled: false
    weight: {dropoff: 1.0, overhang: 0.0}
  - cue: epipolar_depth     # per-feature inverse-depth Kalman filters -> point sensor model: off, it made the
    enabled: false           # default's drop-off false alarms (train, 14 scenes: 2.25 % with it at 0.3, 0.22 % at 0.1,
    weight: {dropoff: 0.0, overhang: 0.0}  # 0.06 % without; recall 0.39 / 0.33 / 0.31; BENCHMARKS.md session 3)
  - cue: expected_flow      # KLT flow vs. floor / room-model hypotheses under the known motion: off, the
    enabled: false           # fusion is as good or better without it and it cost ~10 ms/frame with its tracker
    weight: {dropoff: 0.3, overhang: 0.0}  # (train, 35 scenes: drop R 0.48/0.67 vs 0.47/0.64; BENCHMARKS.md session 3 top)
  - cue: flow_discontinuity # the first paper's cue, with its weaknesses fixed
    weight: {dropoff: 0.5, overhang: 1.0}
  - cue: box_model          # IDE-3D box model: its grid evidence is calibrated to 0 and nothing reads its layout
    enabled: false           # (docs/CUES.md: fused figures identical with and without it, ~8 % of the frame time)
    params: {every_n_frames: 15}
  - cue: depth_oracle       # ground-truth / RGB-D depth from the input folder: the benchmark's upper bound
    enabled: false
  - cue: cnn_depth          # an exported ONNX depth network (docs/CNN.md); needs params.model.path
    enabled: false
    params: {every_n_frames: 6, stride: 4, model: {path: null, kind: inverse_relative, input_size: [256, 256]}}

output:
  frame_every: 0
  maps: true
  checkpoint_every: 0        # rewrite the maps and run.json every N frames (bounds what a kill -9 loses; docs/SAFETY.md)
