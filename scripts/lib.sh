# Shared helpers for fovea's scripts: paths, logging, the package lists. Sourced, never run.
# shellcheck shell=bash

FOVEA_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# Expensive artefacts (ARM sysroots, ccache) live outside the checkout so clean clones and CI reuse them.
FOVEA_CACHE=${FOVEA_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/fovea}
export FOVEA_ROOT FOVEA_CACHE
export CCACHE_DIR=${CCACHE_DIR:-$FOVEA_CACHE/ccache}
# Paths relative to the checkout and no working-directory hash: a fresh clone elsewhere (CI) hits the same cache.
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$FOVEA_ROOT}
export CCACHE_NOHASHDIR=${CCACHE_NOHASHDIR:-1}
export CCACHE_MAXSIZE=${CCACHE_MAXSIZE:-5G}  # every preset of a full run fits (measured 4.3 GB)

say()  { printf '[fovea] %s\n' "$*"; }
die()  { printf '[fovea] error: %s\n' "$*" >&2; exit 1; }

# Runs a command as root: directly when we are root, through sudo otherwise.
as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

# Debian packages for building `fovea` on the host and running the demo (scripts/setup --minimal).
FOVEA_BUILD_PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config file python3
  libopencv-dev libeigen3-dev libapriltag-dev libcamera-dev catch2
  libboost-dev nlohmann-json3-dev libcli11-dev libturbojpeg0-dev libjpeg62-turbo-dev libpng-dev libyuv-dev libexif-dev
  libsystemd-dev libmsgpack-cxx-dev
  # OpenCV's cv::gemm (the offline SfM's descriptor matching) calls whichever libblas.so.3 is selected: Debian's
  # reference BLAS, all that libopencv-dev pulls in, matched the demo's 180 pairs in 43.6 s, ATLAS in 6.0 s
  # (the same model). ATLAS rather than OpenBLAS: OpenBLAS matched templeSparseRing 2x faster with one thread
  # but peaked 4 MB higher, its own threads fight the matcher's, and docs/SFM.md's figures are ATLAS's.
  libatlas3-base
)
# And for the tests (scripts/setup installs both): a fresh machine's demo spends a minute less in apt without them.
FOVEA_TEST_PACKAGES=(
  clang-14 libclang-rt-14-dev  # the libFuzzer targets (fuzz/)
  libceres-dev  # the SfM bundle adjuster's reference (tests/ceres/); never in the ARM sysroots
  python3-websockets python3-msgpack  # the tests/nt4 interop server
  libv4l-dev
)
FOVEA_HOST_PACKAGES=("${FOVEA_BUILD_PACKAGES[@]}" "${FOVEA_TEST_PACKAGES[@]}")
# Benchmark baselines (scripts/setup --bench; scripts/bench_sfm installs them when missing): COLMAP 3.8 for SfM,
# valgrind for instruction counts. Not in the default set: the demo and the tests do not need them.
FOVEA_BENCH_PACKAGES=(colmap valgrind)
# Extra host packages for the ARM cross builds and running their tests under qemu-user.
FOVEA_CROSS_PACKAGES=(crossbuild-essential-arm64 crossbuild-essential-armhf qemu-user mmdebstrap
  qemu-system-arm cpio)  # the last two: the device-test VM (scripts/devices), booting Debian's arm64 kernel
# What goes into each ARM sysroot (extracted, never installed on the host: see docs/CROSS.md).
FOVEA_SYSROOT_PACKAGES=(
  libc6-dev libstdc++-12-dev linux-libc-dev
  libopencv-dev libeigen3-dev libapriltag-dev libcamera-dev libv4l-dev catch2
  libboost-dev nlohmann-json3-dev libcli11-dev libturbojpeg0-dev libjpeg62-turbo-dev libyuv-dev libexif-dev libsystemd-dev
  libmsgpack-cxx-dev
)  # libpng-dev (image_file.cpp) comes with libopencv-dev's dependencies (libfreetype-dev)

# Debian architecture name -> GNU triple.
triple_of() {
  case "$1" in
    arm64) echo aarch64-linux-gnu ;;
    armhf) echo arm-linux-gnueabihf ;;
    *) die "unknown architecture '$1' (arm64 or armhf)" ;;
  esac
}
