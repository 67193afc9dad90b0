#!/usr/bin/env bash
# Installs the Debian 12 packages that pcl_ribbons needs to build, test, benchmark and render.
# Idempotent; run as root. Does nothing when every package is already installed.
set -euo pipefail

packages=(
  cmake g++ make pkg-config
  libpcl-dev pcl-tools libeigen3-dev libflann-dev libnanoflann-dev
  libgtest-dev libbenchmark-dev
  libcli11-dev nlohmann-json3-dev libtinyxml2-dev
  xvfb xauth libgl1-mesa-dri librsvg2-bin
  libx11-dev liblz4-dev python3 python3-catkin-pkg
  pybind11-dev python3-dev python3-numpy python3-pytest
  libopenmpi-dev openmpi-bin
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup-debian: all ${#packages[@]} packages already installed"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "setup-debian: missing packages (${missing[*]}); run this script as root to install them" >&2
  exit 1
fi

echo "setup-debian: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
