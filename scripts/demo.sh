#!/usr/bin/env bash
# `make demo`: the main job. Renders the embedded default scene from every camera of the rover
# (out/demo/<camera>/ and a contact sheet out/demo/views.png), then tours the camera-model tools on
# real flight models; calibrates from rendered datasets, runs the pointing and both handoff
# experiments, and the 10 m approach (a few trials); writes the one-page report out/demo/report.html (scripts/demo_report.py).
set -euo pipefail
BUILD=${1:-build}
M="$BUILD/mastsim"
FLIGHT="$(cd "$(dirname "$0")/.." && pwd)/data/flight-models"
OUT=out/demo
mkdir -p "$OUT"
step() { echo "== $*" >&2; }

step "1/14 render the default scene from each camera (Pancam and Navcam at the given pan/tilt)"
# camera pan tilt
while read -r cam pan tilt; do
  "$M" render --camera "$cam" --pan "$pan" --tilt "$tilt" --spp 16 --out "$OUT/$cam"
done <<'VIEWS'
pancam_left 0.0 -0.10
pancam_right 0.0 -0.10
navcam_left 0.0 -0.40
navcam_right 0.0 -0.40
hazcam_left 0 0
hazcam_right 0 0
VIEWS
if command -v oiiotool >/dev/null; then
  oiiotool "$OUT"/pancam_left/image.png "$OUT"/pancam_right/image.png \
           "$OUT"/navcam_left/image.png "$OUT"/navcam_right/image.png \
           --mosaic:pad=4 2x2 -o "$OUT/mast_views.png"
  oiiotool "$OUT"/hazcam_left/image.png "$OUT"/hazcam_right/image.png --mosaic:pad=4 2x1 -o "$OUT/hazcam_views.png"
  echo "contact sheets: $OUT/mast_views.png $OUT/hazcam_views.png" >&2
fi
/usr/bin/python3 - "$OUT" <<'PY'
import json, sys, os
out = sys.argv[1]
print(f"{'camera':14} {'visible dots':>12} {'tapes':>6} {'tag corners':>11} {'prisms':>6}")
for cam in ["pancam_left", "pancam_right", "navcam_left", "navcam_right", "hazcam_left", "hazcam_right"]:
    t = json.load(open(os.path.join(out, cam, "truth.json")))
    count = lambda k: sum(1 for f in t["features"] if f["kind"] == k and f["visible"])
    print(f"{cam:14} {count('dot'):12d} {count('tape'):6d} {count('tag_corner'):11d} {count('prism'):6d}")
PY

step "2/14 calibration datasets without hardware: camera-cal (Table II) and mast-cal (Fig. 4)"
for plan in camera-cal mast-cal; do
  rm -rf "$OUT/datasets/$plan"
  "$M" dataset --plan "$plan" --out "$OUT/datasets/$plan"
done
echo "$(wc -l < "$OUT/datasets/camera-cal/total_station.csv") total-station rows, $(ls "$OUT"/datasets/*/images/*/*.png | wc -l) images" >&2

step "3/14 calibration from the datasets alone, scored against their truth (paper section III, Table V)"
CAL="$OUT/calibration"
rm -rf "$CAL" "$CAL-4"
"$M" calibrate cameras "$OUT/datasets/camera-cal" --out "$CAL"
"$M" calibrate mast "$OUT/datasets/mast-cal" --cameras "$CAL" --out "$CAL"
"$M" calibrate mast "$OUT/datasets/mast-cal" --cameras "$CAL" --out "$CAL-4" --params 4
echo "reports: $CAL/cameras_report.json, $CAL/mast_report.json, $CAL-4/mast_report.json; residual plots: $CAL/*.png" >&2

step "4/14 Table VI: exact camera pointing, rendered (paper section IV)"
# Campaign folders resume what they hold: a demo run afresh starts from empty ones.
rm -rf "$OUT/pointing" "$OUT/pointing-cal"
"$M" point experiment --camera navcam --trials 50 --ranges 10,6,2 --out "$OUT/pointing"
"$M" point experiment --camera navcam --trials 50 --ranges 10,6,2 --correspondence match --cal "$CAL" --out "$OUT/pointing-cal"

step "5/14 camera handoff Pancam -> Navcam (paper section V, Fig. 6): geometric with the calibrated rig, then refinement from the paper's geometric error"
rm -rf "$OUT/handoff-pn" "$OUT/handoff-nh"
"$M" handoff experiment --from pancam --to navcam --cal "$CAL" --perturb paper --out "$OUT/handoff-pn"
"$M" handoff run "$OUT/handoff-pn/dataset" --cal "$CAL" --method geometric --out "$OUT/handoff-pn/calibrated"
"$M" handoff score "$OUT/handoff-pn/dataset" "$OUT/handoff-pn/calibrated/geometric.csv" --out "$OUT/handoff-pn/calibrated"

step "6/14 camera handoff Navcam -> Hazcam (paper section V, Fig. 8)"
"$M" handoff experiment --from navcam --to hazcam --cal "$CAL" --perturb paper --out "$OUT/handoff-nh"
"$M" handoff run "$OUT/handoff-nh/dataset" --cal "$CAL" --method geometric --out "$OUT/handoff-nh/calibrated"
"$M" handoff score "$OUT/handoff-nh/dataset" "$OUT/handoff-nh/calibrated/geometric.csv" --out "$OUT/handoff-nh/calibrated"
/usr/bin/python3 - "$OUT" <<'PY'
import json, sys, os
out = sys.argv[1]
for h, cams in (("handoff-pn", ("navcam_left", "navcam_right")), ("handoff-nh", ("hazcam_left", "hazcam_right"))):
    r = json.load(open(os.path.join(out, h, "calibrated", "report.json")))
    for c in cams:
        g = r["methods"]["geometric"][c]
        fmt = lambda x: "-" if x is None else f"{x:.3f}"
        print(f"{h} geometric, calibrated rig, {c:13}: median {fmt(g['median_px'])} p95 {fmt(g['p95_px'])} max {fmt(g['max_px'])} px, bias ({fmt(g['bias_px'][0] if g['bias_px'] else None)}, {fmt(g['bias_px'][1] if g['bias_px'] else None)}) px")
PY

step "7/14 model summary: K10 left (CAHVOR) and M2020 Navcam (CAHVORE fish-eye)"
"$M" cmod info "$FLIGHT/k10_black_left.cahvor" | tee "$OUT/k10_left_info.json"
"$M" cmod info "$FLIGHT/m2020_navcam_left_sol670.cahvore" > "$OUT/m2020_navcam_info.json"
grep -E '"(kind|hfov_deg|vfov_deg)"' "$OUT/m2020_navcam_info.json"

step "8/14 unproject the image centre and corners, walk 5 m along each ray, project back"
printf '%s\n' "-0.5 -0.5" "511.5 383.5" "1023.5 767.5" > "$OUT/pixels.txt"
"$M" cmod unproject "$FLIGHT/k10_black_left.cahvor" < "$OUT/pixels.txt" > "$OUT/rays.txt"
awk '{printf "%.17g %.17g %.17g\n", $1+5*$4, $2+5*$5, $3+5*$6}' "$OUT/rays.txt" > "$OUT/points.txt"
"$M" cmod project "$FLIGHT/k10_black_left.cahvor" < "$OUT/points.txt" | paste "$OUT/pixels.txt" - \
  | awk '{printf "pixel (%s, %s) -> 5 m -> (%.12f, %.12f)\n", $1, $2, $3, $4}'

step "9/14 move the model 1 m down and turned 90 degrees about z"
"$M" cmod move "$FLIGHT/k10_black_left.cahvor" --rotation 0.7071067811865476 0 0 0.7071067811865476 \
  --translation 0 0 1 --out "$OUT/k10_left_moved.cahvor"
grep -E '^(C|A) =' "$OUT/k10_left_moved.cahvor"

step "10/14 linearise the fish-eye to CAHV (every output pixel valid)"
"$M" cmod linearize "$FLIGHT/m2020_navcam_left_sol670.cahvore" --width 1280 --height 960 \
  --out "$OUT/m2020_navcam_linear.cahv"
"$M" cmod info "$OUT/m2020_navcam_linear.cahv" | grep -E '"(kind|hs|hfov_deg)"'

step "11/14 rectify the K10 stereo pair: one A, H, V for both, epipolar lines along rows"
"$M" cmod rectify "$FLIGHT/k10_black_left.cahvor" "$FLIGHT/k10_black_right.cahvor" \
  --out-left "$OUT/k10_left_rect.cahv" --out-right "$OUT/k10_right_rect.cahv"
# The point 5 m along the left camera's central ray: same row in both rectified images.
sed -n 2p "$OUT/points.txt" | "$M" cmod project "$OUT/k10_left_rect.cahv" | sed 's/^/left  rectified (u v): /'
sed -n 2p "$OUT/points.txt" | "$M" cmod project "$OUT/k10_right_rect.cahv" | sed 's/^/right rectified (u v): /'

step "12/14 the 10 m approach with visual tracking and two handoffs (paper section II, Table I), calibrated rig"
rm -rf "$OUT/approach"
"$M" approach --trials 4 --cal "$CAL" --out "$OUT/approach"

step "13/14 no NaN or infinity in any JSON or CSV the demo wrote (degenerate geometry ends in a status, docs/errors.md)"
/usr/bin/python3 "$(cd "$(dirname "$0")" && pwd)/check-finite.py" "$OUT"

step "14/14 the one-page report: what was simulated, what the solvers recovered, the paper's figures beside"
REPORT=$(/usr/bin/python3 "$(cd "$(dirname "$0")" && pwd)/demo_report.py" "$OUT")
echo "report: $REPORT (one self-contained page: open it in a browser)" >&2
step "done: outputs in $OUT/, the report in $REPORT"
