#!/usr/bin/env bash
# `make demo`: the main job. For now a short tour of the camera models on real flight models;
# later work grows it into the full campaign on the embedded default scene.
set -euo pipefail
BUILD=${1:-build}
M="$BUILD/mastsim"
FLIGHT="$(cd "$(dirname "$0")/.." && pwd)/../shared/ref/flight-models"
[[ -d "$FLIGHT" ]] || FLIGHT="$(cd "$(dirname "$0")/.." && pwd)/tests/data/good_models"
OUT=out/demo
mkdir -p "$OUT"
step() { echo "== $*" >&2; }

step "1/5 model summary: K10 left (CAHVOR) and M2020 Navcam (CAHVORE fish-eye)"
"$M" cmod info "$FLIGHT/k10_black_left.cahvor" | tee "$OUT/k10_left_info.json"
"$M" cmod info "$FLIGHT/m2020_navcam_left_sol670.cahvore" > "$OUT/m2020_navcam_info.json"
grep -E '"(kind|hfov_deg|vfov_deg)"' "$OUT/m2020_navcam_info.json"

step "2/5 unproject the image centre and corners, walk 5 m along each ray, project back"
printf '%s\n' "-0.5 -0.5" "511.5 383.5" "1023.5 767.5" > "$OUT/pixels.txt"
"$M" cmod unproject "$FLIGHT/k10_black_left.cahvor" < "$OUT/pixels.txt" > "$OUT/rays.txt"
awk '{printf "%.17g %.17g %.17g\n", $1+5*$4, $2+5*$5, $3+5*$6}' "$OUT/rays.txt" > "$OUT/points.txt"
"$M" cmod project "$FLIGHT/k10_black_left.cahvor" < "$OUT/points.txt" | paste "$OUT/pixels.txt" - \
  | awk '{printf "pixel (%s, %s) -> 5 m -> (%.12f, %.12f)\n", $1, $2, $3, $4}'

step "3/5 move the model 1 m down and turned 90 degrees about z"
"$M" cmod move "$FLIGHT/k10_black_left.cahvor" --rotation 0.7071067811865476 0 0 0.7071067811865476 \
  --translation 0 0 1 --out "$OUT/k10_left_moved.cahvor"
grep -E '^(C|A) =' "$OUT/k10_left_moved.cahvor"

step "4/5 linearise the fish-eye to CAHV (every output pixel valid)"
"$M" cmod linearize "$FLIGHT/m2020_navcam_left_sol670.cahvore" --width 1280 --height 960 \
  --out "$OUT/m2020_navcam_linear.cahv"
"$M" cmod info "$OUT/m2020_navcam_linear.cahv" | grep -E '"(kind|hs|hfov_deg)"'

step "5/5 rectify the K10 stereo pair: one A, H, V for both, epipolar lines along rows"
"$M" cmod rectify "$FLIGHT/k10_black_left.cahvor" "$FLIGHT/k10_black_right.cahvor" \
  --out-left "$OUT/k10_left_rect.cahv" --out-right "$OUT/k10_right_rect.cahv"
# The point 5 m along the left camera's central ray: same row in both rectified images.
sed -n 2p "$OUT/points.txt" | "$M" cmod project "$OUT/k10_left_rect.cahv" | sed 's/^/left  rectified (u v): /'
sed -n 2p "$OUT/points.txt" | "$M" cmod project "$OUT/k10_right_rect.cahv" | sed 's/^/right rectified (u v): /'
step "done: outputs in $OUT/"
