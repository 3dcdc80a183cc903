# Vulcan-like wheelchair: forward camera at about 1.0 m, level, 640x480.
# Intrinsics come from the camera's ROS calibration file (camera_calibration format).
version: 1

camera:
  camera_info: auto          # replace with the path of the chair's camera_info.yaml

mounting:
  auto: false                # the chair's mounting is fixed: do not read it from the data
  height: 1.0
  pitch_deg: 0.0
  x: 0.35                    # camera ahead of the base origin (between the drive wheels)

grid:
  resolution: 0.05
  size: 12.0
  lethal_probability: 0.8

hazard:
  band_min: 0.05
  band_max: 1.6              # seated user's head height
  max_range: 4.0

odometry:
  sources:
    - kind: external         # SLAM poses (the chair runs LIDAR SLAM)

cues:
  - cue: depth_oracle
    enabled: true
    params: {stride: 6}
