#!/usr/bin/env bash
# Builds the whole tree with the Asan build type (cmake/Sanitizers.cmake:
# AddressSanitizer + UndefinedBehaviorSanitizer, -O1 -g, no recovery) and
# runs the test suite under it. Not part of CI: on 2 cores the cold build
# alone takes longer than CI's budget for the whole run (docs/reliability.md).
#
#   tests/sanitizers/run.sh [extra ctest arguments, e.g. -R store -L unit]
#
# Environment: BUILD_DIR (default build-asan), JOBS (default 2), EXCLUDE
# (a ctest -E regex; default: the deploy manifest tests, which compare the
# Dockerfile's runtime packages with the libraries the build's binaries
# link: an Asan build links libasan/libubsan, so they only apply to
# Release). Exit status: ctest's.
set -euo pipefail
cd "$(dirname "$0")/../.."

build=${BUILD_DIR:-build-asan}
jobs=${JOBS:-2}
# Benchmarks are timing programs, not tests: not built here.
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Asan -DTRANSEG_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$build" -j"$jobs"

# Leaks count (LeakSanitizer runs at exit); the first report of any kind
# ends the test that made it. The suppressions name only third-party code.
# fast_unwind_on_malloc=0: Debian's OpenCV has no frame pointers, so the
# fast unwinder stops inside it and leak stacks cannot be matched against
# the suppressions (or attributed) without the slow one.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:check_initialization_order=1:fast_unwind_on_malloc=0}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/tests/sanitizers/lsan.supp:print_suppressions=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
args=(--test-dir "$build" --output-on-failure -j"$jobs")
args+=(-E "${EXCLUDE:-^deploy_manifests}")
ctest "${args[@]}" "$@"
