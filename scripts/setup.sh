#!/usr/bin/env bash
# Installs everything monohazard, its simulator and its tests need on a fresh Debian machine:
# the Mesa libraries MuJoCo renders with offscreen (EGL / OSMesa), Debian's ROS 1 (roscore and
# rospy for the live node and its test against a real master, docs/ROS.md), then the Python package.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PKGS="libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libosmesa6"
# ROS 1 from Debian bookworm's own archive (ros-core: roscore, rosmaster, rosout, rosbag, rostopic).
# rospy is installed for /usr/bin/python3; monohazard.ros.ros1 appends its dist-packages to sys.path.
ROS_APT_PKGS="ros-core python3-rospy python3-rosbag python3-std-msgs python3-sensor-msgs python3-nav-msgs \
python3-geometry-msgs python3-tf2-msgs"
APT_PKGS="$APT_PKGS $ROS_APT_PKGS"
missing=""
for p in $APT_PKGS; do
  dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
if [ -n "$missing" ]; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
fi

python3 -m pip install -q --disable-pip-version-check -e ".[sim,cnn,ros,dev]"
