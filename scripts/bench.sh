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
# The renderer against the bare Embree loop on the same rays, and one full Navcam frame.
"$BUILD/mastsim" bench render --camera navcam_left --tilt -0.35 | tee out/bench/render_navcam.json
