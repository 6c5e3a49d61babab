#!/usr/bin/env bash
# `make bench`: every benchmark program, results as JSON in out/bench/ and a table on stdout.
set -euo pipefail
BUILD=${1:-build}
mkdir -p out/bench
for b in "$BUILD"/bench/bench_*; do
  [[ -x "$b" ]] || continue
  name=$(basename "$b")
  "$b" --benchmark_min_time=0.2 --benchmark_out="out/bench/$name.json" --benchmark_out_format=json
done
# The renderer against the bare Embree loop on the same rays, and one full Navcam frame: with
# Embree's own choice of kernels, then with each ISA forced that this CPU runs (docs/render.md).
"$BUILD/mastsim" bench render --camera navcam_left --tilt -0.35 | tee out/bench/render_navcam.json
for isa in sse4.2 avx avx2 avx512; do
  if MASTSIM_EMBREE_ISA=$isa "$BUILD/mastsim" bench render --camera navcam_left --tilt -0.35 \
       > "out/bench/render_navcam_$isa.json" 2> "out/bench/render_navcam_$isa.err"; then
    rm -f "out/bench/render_navcam_$isa.err"
  else
    echo "render bench: $isa skipped: $(cat "out/bench/render_navcam_$isa.err")" >&2
    rm -f "out/bench/render_navcam_$isa.json" "out/bench/render_navcam_$isa.err"
  fi
done
/usr/bin/python3 - out/bench <<'PY'
import glob, json, os, sys
print(f"{'ISA':8} {'packet':>6} {'fraction of Embree':>18} {'frame s':>8} {'Embree Mrays/s':>14}")
for f in sorted(glob.glob(os.path.join(sys.argv[1], "render_navcam_*.json"))):
    r = json.load(open(f))
    print(f"{r['embree_isa']:8} {r['packet_width']:6d} {r['renderer_fraction_of_embree']:18.3f} {r['frame_s']:8.3f} "
          f"{r['embree_rays_per_s'] / 1e6:14.1f}")
PY
