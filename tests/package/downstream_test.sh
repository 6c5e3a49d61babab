#!/usr/bin/env bash
# The installed package as a user meets it (examples/downstream/), from both ways of installing:
#  1. `cmake --install` into a temporary prefix;
#  2. the Debian package (CPack, as `make package` makes it), unpacked into a temporary root.
# For each: configure the example against it with CMAKE_PREFIX_PATH alone, build it, run its
# tests, and run the installed `mastsim` binary. A package that does not install, a header that is
# not installed, or a dependency that is not exported fails here.
# Usage: downstream_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1
src=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# A project configured and built against a prefix with nothing but CMAKE_PREFIX_PATH: no hints
# in the environment, no package registry.
configure_and_build() {  # SOURCE BINARY PREFIX
  env -u CMAKE_PREFIX_PATH -u mastsim_DIR cmake -S "$1" -B "$2" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$3" -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF > "$2.configure.log" 2>&1 \
    || { cat "$2.configure.log"; exit 1; }
  cmake --build "$2" -j 2 > "$2.build.log" 2>&1 || { cat "$2.build.log"; exit 1; }
}

check_prefix() {  # PREFIX NAME
  local prefix=$1 name=$2
  test -f "$prefix/lib/cmake/mastsim/mastsimConfig.cmake"
  test -f "$prefix/lib/cmake/mastsim/mastsimConfigVersion.cmake"
  test -f "$prefix/lib/mastsim/libmastsim_oiio.so"
  # Internal headers stay out (cmake/package.cmake).
  if grep -rl "// Internal to " "$prefix/include"; then
    echo "$name: internal headers were installed" >&2
    exit 1
  fi
  configure_and_build "$src/examples/downstream" "$tmp/example-$name" "$prefix"
  ctest --test-dir "$tmp/example-$name" --output-on-failure | tail -3
  # The installed binary, from the prefix, finds its image module there (an image is written).
  "$prefix/bin/mastsim" render --camera navcam_left --spp 1 --out "$tmp/render-$name" 2> /dev/null
  test -s "$tmp/render-$name/image.png"
  echo "$name: the example passed, and the installed mastsim rendered an image"
}

prefix=$tmp/prefix
cmake --install "$build" --prefix "$prefix" > "$tmp/install.log"
echo "install: $(grep -c Installing "$tmp/install.log") files into $prefix"
configure_and_build "$src/tests/package/all_headers" "$tmp/all_headers" "$prefix"
echo "install: every public header compiles against its layer's target"
check_prefix "$prefix" install

# The .deb: its Depends are RUNTIME_PACKAGES of scripts/install-deps.sh, its files those of the
# install under /usr.
(cd "$tmp" && cpack --config "$build/CPackConfig.cmake" -G DEB -B "$tmp/deb" > "$tmp/cpack.log") \
  || { cat "$tmp/cpack.log"; exit 1; }
deb=$(ls "$tmp"/deb/mastsim_*.deb)
depends=$(dpkg-deb -f "$deb" Depends)
expected=$(bash -c "source <(sed -n '/^RUNTIME_PACKAGES=(/,/^)/p' '$src/scripts/install-deps.sh'); echo \"\${RUNTIME_PACKAGES[*]}\"")
if [[ "$depends" != "${expected// /, }" ]]; then
  echo "deb Depends '$depends' is not install-deps.sh's RUNTIME_PACKAGES '$expected'" >&2
  exit 1
fi
echo "deb: $(basename "$deb"), Depends: $depends"
dpkg-deb -x "$deb" "$tmp/root"
check_prefix "$tmp/root/usr" deb
