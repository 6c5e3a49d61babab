#!/usr/bin/env bash
# The installed package as a user meets it (examples/downstream/): install this build into a
# temporary prefix, configure the example against it with CMAKE_PREFIX_PATH alone, build it and
# run its tests; and run the installed `mastsim` binary from the prefix. A package that does not
# install, a header that is not installed, or a dependency that is not exported fails here.
# Usage: downstream_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1
src=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
prefix=$tmp/prefix

cmake --install "$build" --prefix "$prefix" > "$tmp/install.log"
echo "installed $(wc -l < "$tmp/install.log") files into $prefix"
test -f "$prefix/lib/cmake/mastsim/mastsimConfig.cmake"
test -f "$prefix/lib/cmake/mastsim/mastsimConfigVersion.cmake"
test -f "$prefix/lib/mastsim/libmastsim_oiio.so"
# Internal headers stay out (cmake/package.cmake).
if grep -rl "// Internal to " "$prefix/include"; then
  echo "internal headers were installed" >&2
  exit 1
fi

# A project configured and built against the prefix with nothing but CMAKE_PREFIX_PATH: no hints
# in the environment, no package registry.
configure_and_build() {  # SOURCE BINARY
  env -u CMAKE_PREFIX_PATH -u mastsim_DIR cmake -S "$1" -B "$2" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF > "$2.configure.log" 2>&1 \
    || { cat "$2.configure.log"; exit 1; }
  cmake --build "$2" -j 2 > "$2.build.log" 2>&1 || { cat "$2.build.log"; exit 1; }
}
configure_and_build "$src/tests/package/all_headers" "$tmp/all_headers"
echo "every installed header compiles alone against its layer's target"
configure_and_build "$src/examples/downstream" "$tmp/example"
ctest --test-dir "$tmp/example" --output-on-failure

# The installed binary, from the prefix, finds its image module there (an image is written).
"$prefix/bin/mastsim" render --camera navcam_left --spp 1 --out "$tmp/render" > /dev/null
test -s "$tmp/render/image.png"
echo "installed mastsim rendered $tmp/render/image.png"
