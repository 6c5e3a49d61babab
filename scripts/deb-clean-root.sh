#!/usr/bin/env bash
# The .deb on a clean Debian 12 root (docs/testing.md): make a minimal bookworm root with
# mmdebstrap (plus cmake, ninja and g++ for the user's side), `apt install` the package there,
# then build examples/downstream/ with no hints at all (the package is under /usr) and run its
# tests and the installed `mastsim`. Needs root, network and mmdebstrap (not in install-deps.sh:
# only this check uses it). Not part of `make test`: it downloads some 600 packages.
# Usage: scripts/deb-clean-root.sh build/mastsim_<version>_<arch>.deb [ROOT_DIR (reused if present)]
set -euo pipefail
deb=$(realpath "$1")
src=$(cd "$(dirname "$0")/.." && pwd)
root=${2:-$(mktemp -d)/root}
if [[ ! -d "$root/usr" ]]; then
  mmdebstrap --variant=apt --include=cmake,ninja-build,g++,make bookworm "$root" http://deb.debian.org/debian
fi
cp /etc/resolv.conf "$root/etc/resolv.conf"
mount -t proc proc "$root/proc"
trap 'umount "$root/proc"' EXIT
cp "$deb" "$root/tmp/mastsim.deb"
rm -rf "$root/tmp/downstream" "$root/tmp/downstream-build" "$root/tmp/render"
cp -r "$src/examples/downstream" "$root/tmp/downstream"
chroot "$root" apt-get update -qq  # mmdebstrap leaves no package lists
chroot "$root" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends /tmp/mastsim.deb
chroot "$root" sh -euc '
  cd /tmp
  cmake -S downstream -B downstream-build -G Ninja -DCMAKE_BUILD_TYPE=Release > /dev/null
  cmake --build downstream-build
  ctest --test-dir downstream-build --output-on-failure
  mastsim render --camera navcam_left --spp 1 --out /tmp/render
  ls -l /tmp/render'
echo "clean root $root: the .deb installed, the example passed, mastsim rendered"
