#!/usr/bin/env bash
# The one list of Debian packages mastsim needs to build, test, benchmark and run its demo.
# Installs only what is missing (apt-get update first, only when something must be installed).
set -euo pipefail

# What the installed package needs (the Debian package's Depends, read by cmake/package.cmake):
# the libraries mastsim links and the CMake packages mastsimConfig.cmake finds. The -dev packages,
# because a user's build links the static libraries against them (they pull in the shared ones).
RUNTIME_PACKAGES=(
  libeigen3-dev libceres-dev
  libembree-dev libtbb-dev
  libopenimageio-dev
  libopencv-dev libapriltag-dev
  nlohmann-json3-dev
  libgtest-dev libgmock-dev
)
# What building, testing, benchmarking and the demo need beyond that. slurm-wlm and munge: the
# scale-out test brings up a private one-node Slurm (tests/slurm/, docs/scale-out.md).
BUILD_PACKAGES=(
  build-essential cmake ninja-build pkg-config
  openimageio-tools
  libtinygltf-dev libstb-dev
  libcli11-dev
  libbenchmark-dev
  python3 python3-numpy python3-mrcal mrcal
  python3-dev pybind11-dev python3-pytest python3-opencv   # the mastsim Python module, its tests and examples (python/, tests/python/)
  python3-venv python3-pip python3-setuptools python3-wheel   # `pip install .` (pyproject.toml, setup.py; test pip_install)
  chromium
  slurm-wlm munge
  clang-14 libfuzzer-14-dev   # make fuzz (libFuzzer targets, docs/fuzzing.md)
  blender   # the scene export's import test and bench/cycles (docs/render.md, "Export to glTF")
)
PACKAGES=("${RUNTIME_PACKAGES[@]}" "${BUILD_PACKAGES[@]}")

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]} == 0)); then
  exit 0
fi

echo "install-deps: installing ${missing[*]}" >&2
SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
