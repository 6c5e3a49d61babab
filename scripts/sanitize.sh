#!/usr/bin/env bash
# The whole test suite under a sanitizer, in its own build folder (docs/fuzzing.md). Not part of
# `make test`: the instrumented build and suite take far longer than CI's run.
#   scripts/sanitize.sh address [BUILD_DIR] [JOBS]   ASan + UBSan (gcc), every test
#   scripts/sanitize.sh thread  [BUILD_DIR] [JOBS]   TSan (gcc), the renderer's, dataset and
#                                                    calibration tests (TSAN_TESTS below)
# Exit 0 only when the build succeeds and every test passes with no sanitizer report.
# Suppressions (scripts/sanitizers/*.supp) name only uninstrumented system libraries.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:?usage: sanitize.sh address|thread [BUILD_DIR] [JOBS]}
jobs=${3:-$(nproc)}
supp=$PWD/scripts/sanitizers
case $mode in
  address)
    build=${2:-build-asan}
    # -fno-sanitize-recover: a UBSan report aborts the test that made it, so it cannot pass.
    # EIGEN_MALLOC_ALREADY_ALIGNED=1: under __SANITIZE_ADDRESS__ Eigen 3.4 stops trusting glibc's
    # 16-byte malloc and allocates with its own offset ("handmade") blocks, while Debian's Ceres,
    # built without ASan, frees Eigen storage with plain free(): the two halves of one Eigen
    # template meet in ceres::Covariance and ASan reports a bad free (docs/fuzzing.md). Both
    # sides then allocate as the uninstrumented library does.
    flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g1 -DEIGEN_MALLOC_ALREADY_ALIGNED=1"
    # intercept_tls_get_addr=0: LeakSanitizer's tracer reads the dynamic TLS ranges it records
    # from __tls_get_addr, and it misreads glibc's TLS block header one time in a few hundred
    # (the header test is an alignment check that new glibc blocks can pass), gets an illegal
    # range ("DTLS 23 at 0x000000003807-0x000800004909") and crashes ("Tracer caught signal 11",
    # google/sanitizers#1322; every thread's blocks are read, so a render's TBB workers make it
    # likely). Without the interception the leak check still scans each thread's stack and static
    # TLS; only blocks held by dlopen'ed libraries' dynamic TLS go unscanned (docs/fuzzing.md).
    export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1:check_initialization_order=1:intercept_tls_get_addr=0"
    export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$supp/ubsan.supp"
    export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
    # OpenImageIO on the caller's thread (the images are the same bytes): fewer threads whose TLS
    # blocks LeakSanitizer's tracer reads, which made the crash above rarer before its cause was
    # found (docs/fuzzing.md, sessions 15 and 16).
    export OPENIMAGEIO_THREADS=1
    ;;
  thread)
    build=${2:-build-tsan}
    flags="-fsanitize=thread -fno-omit-frame-pointer -g1"
    export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp"
    ;;
  *) echo "sanitize.sh: mode must be address or thread" >&2; exit 2 ;;
esac

bash scripts/install-deps.sh
# No Python module (python/): an instrumented extension cannot be loaded into the uninstrumented
# /usr/bin/python3 (the sanitizer's runtime must come first), so its test could only fail here.
# MASTSIM_TEST_TIME_SCALE: the instrumented programs run several times slower (an ASan
# `mastsim approach --trials 1` takes minutes), so the script tests' time limits are scaled.
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DMASTSIM_BUILD_BENCH=OFF -DMASTSIM_BUILD_PYTHON=OFF \
  -DMASTSIM_TEST_TIME_SCALE=10 \
  -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="$flags" -DCMAKE_SHARED_LINKER_FLAGS="$flags" \
  -DCMAKE_MODULE_LINKER_FLAGS="$flags" > "$build.configure.log" 2>&1 || { cat "$build.configure.log"; exit 1; }
rm -f "$build.configure.log"
if [[ $mode == address ]]; then
  # SANITIZE_TARGETS (default: everything) narrows a run to some programs and their tests.
  cmake --build "$build" -j "$jobs" --target ${SANITIZE_TARGETS:-all}
else
  # Only the programs whose tests run under TSan (TSAN_TARGETS): by default the renderer's tests,
  # the CLI (the dataset and calibration tests run it) and the calibration's.
  cmake --build "$build" -j "$jobs" --target ${TSAN_TARGETS:-test_render mastsim test_cli test_calib test_e2e}
fi

# The downstream_package test configures examples/downstream/ against the installed (instrumented)
# libraries: CMake takes these flags from the environment for that fresh project.
export CXXFLAGS="$flags" LDFLAGS="$flags"
if [[ $mode == address ]]; then
  select=()
  # The tests of the programs built: not the placeholders of the others, nor the tests that
  # run the CLI or install the package.
  [[ -n ${SANITIZE_TARGETS:-} ]] && select=(-E '_NOT_BUILT$|^(downstream_package|mrcal_crosscheck|report_html|blender_import)$')
  log=$build/sanitize_ctest.log
  set +e
  ctest --test-dir "$build" --output-on-failure -j "$jobs" --timeout 3000 "${select[@]}" 2>&1 | tee "$log"
  rc=${PIPESTATUS[0]}
  set -e
  if ((rc != 0)); then
    # LeakSanitizer's own stop-the-world tracer sometimes crashes at a process's exit ("Tracer
    # caught signal 11 ... LeakSanitizer has encountered a fatal error"), after the test passed:
    # not a report (google/sanitizers#1353). Only when every failure is that crash are the failed
    # tests run once more; any other failure fails the run.
    if python3 scripts/sanitizers/only_tracer_crashes.py "$log"; then
      echo "sanitize: every failure was LeakSanitizer's tracer crash at exit; running those tests again" >&2
      ctest --test-dir "$build" --output-on-failure --timeout 3000 --rerun-failed
    else
      exit "$rc"
    fi
  fi
else
  # TSAN_TESTS: the tests whose code runs threads: the renderer's TBB loops and the sensor, the
  # dataset writer (through the renderer) and the calibrations' std::thread workers.
  TSAN_TESTS=${TSAN_TESTS:-'^(Render|RenderCli|Sensor|Truth|Exposure|EmbreeDevice|Views/Golden|DatasetCli|CalibrateCli|CahvorFit|MastFit|DetectBoards|BoardFit|LinearCahv)\.'}
  ctest --test-dir "$build" --output-on-failure -j "$jobs" --timeout 3000 -R "$TSAN_TESTS"
fi
