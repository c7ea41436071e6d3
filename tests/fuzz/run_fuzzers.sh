#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan + libFuzzer) and runs
# each for a bounded time. A developer script, not part of CI: it needs
# clang-14 and libclang-rt-14-dev (Debian), which deploy/install-deps.sh does
# not install. See docs/reliability.md.
#
#   tests/fuzz/run_fuzzers.sh [SECONDS_PER_TARGET (default 60)] [TARGET ...]
#
# Environment: BUILD_DIR (default build-fuzz), JOBS (default 2),
# TRANSEG_FUZZ_RSS_MB (default 2048, libFuzzer's -rss_limit_mb).
#
# Each target runs over a scratch copy of corpus/<target>/ (new coverage
# inputs stay out of the repository); a crash, leak, timeout or OOM input is
# written to corpus/<target>/crash-* (libFuzzer's artifact prefix) so that
# the ctest replay keeps it once fixed. Exit status: 0 when every target ran
# its time without a finding, 1 otherwise (the findings are listed).
set -euo pipefail
cd "$(dirname "$0")/../.."

seconds=${1:-60}
shift || true
all_targets=(npy safetensors torch_checkpoint pickle image label_map mask_request)
targets=("${@:-${all_targets[@]}}")
build=${BUILD_DIR:-build-fuzz}
jobs=${JOBS:-2}

if ! ls /usr/lib/llvm-14/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a >/dev/null 2>&1; then
  echo "run_fuzzers.sh: libFuzzer not found; apt-get install clang-14 libclang-rt-14-dev" >&2
  exit 2
fi

# -O1 -g with assertions on (no NDEBUG): findings should be loud and readable.
CC=clang-14 CXX=clang++-14 cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Debug \
  -DCMAKE_CXX_FLAGS="-O1 -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer" \
  -DTRANSEG_WERROR=OFF -DTRANSEG_FUZZ=ON -DTRANSEG_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$build" -j"$jobs" --target "${targets[@]/#/fuzz_}"

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
failed=()
for target in "${targets[@]}"; do
  corpus=tests/fuzz/corpus/$target
  work=$(mktemp -d)
  cp "$corpus"/* "$work"/
  echo "=== fuzz_$target for ${seconds}s"
  if "$build/tests/fuzz/fuzz_$target" "$work" -max_total_time="$seconds" \
      -rss_limit_mb="${TRANSEG_FUZZ_RSS_MB:-2048}" -timeout=10 -print_final_stats=1 \
      -artifact_prefix="$corpus/" 2>"$work.log"; then
    grep -E "^(stat::number_of_executed_units|stat::new_units_added|#[0-9]+ +DONE)" "$work.log" || true
  else
    tail -40 "$work.log"
    failed+=("$target")
  fi
  rm -rf "$work" "$work.log"
done
if ((${#failed[@]})); then
  echo "run_fuzzers.sh: findings in: ${failed[*]} (inputs under tests/fuzz/corpus/<target>/)" >&2
  exit 1
fi
echo "run_fuzzers.sh: every target ran ${seconds}s without a finding"
