#!/usr/bin/env bash
# `make fuzz [FUZZ_SECONDS=N]`: builds the libFuzzer targets (fuzz/, docs/fuzzing.md) with clang 14
# and -fsanitize=fuzzer,address,undefined in their own build folder, then runs each target for N
# seconds, one after the other, from its seed corpus (fuzz/corpus/<target>/) and the regression
# inputs (tests/data/fuzz-regressions/<target>/), with its dictionary (fuzz/dict/<target>.dict).
# Prints each target's executions, executions per second and findings; exits 1 when any target
# found something (its input is in BUILD/findings/<target>/).
#   scripts/fuzz.sh [BUILD_DIR] [SECONDS] [JOBS]
#   FUZZ_TARGETS="model_file gltf"   only these targets
#   FUZZ_RUNS=1000000                stop a target after this many executions (or SECONDS)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-fuzz}
seconds=${2:-60}
jobs=${3:-$(nproc)}
src=$PWD

bash scripts/install-deps.sh
# EIGEN_MALLOC_ALREADY_ALIGNED=1: Eigen allocates as Debian's uninstrumented Ceres does (scripts/sanitize.sh).
flags="-O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -DEIGEN_MALLOC_ALREADY_ALIGNED=1"
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_COMPILER=clang++-14 \
  -DMASTSIM_BUILD_FUZZ=ON -DMASTSIM_BUILD_TESTS=OFF -DMASTSIM_BUILD_BENCH=OFF \
  -DCMAKE_CXX_FLAGS="$flags" > "$build.configure.log" 2>&1 || { cat "$build.configure.log"; exit 1; }
rm -f "$build.configure.log"
cmake --build "$build" -j "$jobs" --target fuzz_all

targets=${FUZZ_TARGETS:-$(sed -n 's/^set(MASTSIM_FUZZ_TARGETS \(.*\))$/\1/p' fuzz/CMakeLists.txt)}
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
summary=()
found=0
for t in $targets; do
  corpus=$build/corpus/$t
  findings=$build/findings/$t
  # This run's findings only: an earlier run's crash (already copied or fixed) is not counted again.
  rm -rf "$findings"
  mkdir -p "$corpus" "$findings"
  seeds=()
  for d in "fuzz/corpus/$t" "tests/data/fuzz-regressions/$t"; do
    [[ -d $d ]] && seeds+=("$src/$d")
  done
  opts=(-max_total_time="$seconds" -timeout=20 -rss_limit_mb=3072 -max_len=65536 -print_final_stats=1
        -artifact_prefix="$findings/")
  [[ -f fuzz/dict/$t.dict ]] && opts+=(-dict="$src/fuzz/dict/$t.dict")
  [[ -n ${FUZZ_RUNS:-} ]] && opts+=(-runs="$FUZZ_RUNS")
  log=$build/fuzz_$t.log
  echo "fuzz: $t for up to ${seconds} s (log: $log)" >&2
  rc=0
  "$build/fuzz_$t" "${opts[@]}" "$corpus" "${seeds[@]}" > "$log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  n=$(find "$findings" -type f | wc -l)
  if ((rc != 0 || n > 0)); then
    found=1
    grep -m 3 -E "ERROR|finding|runtime error|Test unit written" "$log" >&2 || tail -20 "$log" >&2
  fi
  summary+=("$(printf '%-12s %12s execs %8s execs/s %3d findings (exit %d)' "$t" "${execs:-?}" "${rate:-?}" "$n" "$rc")")
done
printf '%s\n' "${summary[@]}"
exit $found
