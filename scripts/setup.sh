#!/usr/bin/env bash
# Installs everything monohazard, its simulator and its tests need on a fresh Debian machine:
# the Mesa libraries MuJoCo renders with offscreen (EGL / OSMesa), then the Python package.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PKGS="libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libosmesa6"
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
