#!/usr/bin/env bash
# Regenerates golden/: the reference renders that tests/e2e/golden_test.cpp compares against.
# Run after a deliberate change to the renderer, look at the new images, and commit them.
#   bash scripts/regenerate-golden.sh [build]
set -euo pipefail
cd "$(dirname "$0")/.."
M="${1:-build}/mastsim"
# view: camera pan tilt
while read -r view camera pan tilt; do
  rm -rf "golden/$view"
  "$M" render golden/scene.json --camera "$camera" --pan "$pan" --tilt "$tilt" --spp 9 --seed 3 --out "golden/$view"
  rm -f "golden/$view/ids.png"
done <<'VIEWS'
cahv mast_cahv 0.0 -0.35
cahvor mast_cahvor 0.25 -0.45
cahvore body_cahvore 0 0
VIEWS
