#!/bin/sh
# Installs the Debian 12 packages Acus needs to build, test and run.
# apt-get runs only when at least one package is missing, so repeated runs are quick.
set -eu

PACKAGES="
build-essential cmake make pkg-config git
libeigen3-dev
libsuitesparse-dev libopenblas-dev
libbullet-dev
libopencv-core-dev libopencv-imgproc-dev libopencv-imgcodecs-dev
libimgui-dev libglfw3-dev libosmesa6-dev
libopenigtlink-dev
libgdcm-dev
libplplot-dev plplot-driver-cairo
libtomlplusplus-dev libcli11-dev nlohmann-json3-dev
libgtest-dev libgmock-dev libbenchmark-dev zlib1g-dev
clang libclang-rt-14-dev
xvfb xauth
calculix-ccx
"

missing=""
for p in $PACKAGES; do
  if ! dpkg-query -W -f='${Status}\n' "$p" 2>/dev/null | grep -q '^install ok installed$'; then
    missing="$missing $p"
  fi
done

if [ -z "$missing" ]; then
  exit 0
fi

echo "install-deps: installing:$missing"
if [ "$(id -u)" -ne 0 ]; then
  SUDO=sudo
else
  SUDO=
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
# shellcheck disable=SC2086
$SUDO apt-get install -y -qq --no-install-recommends $missing
