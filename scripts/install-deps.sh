#!/usr/bin/env bash
# Installs every Debian package the project builds, tests and runs with. Idempotent: packages
# already present are skipped, so a second run costs one dpkg query. Run as root.
#
#   scripts/install-deps.sh            # build + test dependencies
#
# Nothing is vendored: every library comes from Debian.
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake ninja-build ccache clang libclang-rt-14-dev libfuzzer-14-dev
  clang-format clang-tidy
  # libraries
  libeigen3-dev libboost-dev libusb-1.0-0-dev libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libcli11-dev libpng-dev libembree-dev libglpk-dev glpk-utils
  # independent peers and the VM rig (real kernel CAN and USB stacks)
  tshark qemu-system-x86 busybox-static can-utils iproute2
  # Monte Carlo campaigns beyond one machine (mpirun)
  libopenmpi-dev openmpi-bin
  # reports
  python3 python3-matplotlib python3-numpy imagemagick
  # the campaign report is checked in a real browser (headless)
  chromium
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps: missing packages (${missing[*]}); run this script as root" >&2
  exit 1
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
# tshark asks whether non-root users may capture; the answer does not matter here.
echo "wireshark-common wireshark-common/install-setuid boolean false" | debconf-set-selections
stamp=/var/lib/apt/periodic/lidar-hil-update-stamp
if [ ! -f "$stamp" ] || [ -n "$(find "$stamp" -mmin +360 2>/dev/null)" ]; then
  apt-get update -q
  mkdir -p "$(dirname "$stamp")" && touch "$stamp"
fi
apt-get install -y -q --no-install-recommends "${missing[@]}"
