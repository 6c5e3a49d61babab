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
