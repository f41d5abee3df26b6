#!/usr/bin/env bash
# Fuzzes the scenario loader (tests/fuzz/fuzz_scenario.cpp) with libFuzzer for SECONDS (default 60).
#   deploy/fuzz.sh [SECONDS]
# Installs the project's packages (deploy/setup.sh) and clang if missing, configures build-fuzz/
# with clang and ARMADA_FUZZ=ON, builds only the fuzz target, and runs it on a copy of the
# scenario files (scenarios/*.txtpb, scenarios/faults/...) in a temporary directory. Exits
# non-zero when the fuzzer finds a crash, a leak or a timeout; the input that caused it is left
# in $FUZZ_ARTIFACTS (default build-fuzz/artifacts/), as crash-*, leak-*, timeout-* or oom-*.
# Environment: FUZZ_JOBS (build parallelism, default nproc), FUZZ_MAX_LEN (default 16384),
# FUZZ_TIMEOUT (seconds one input may take, default 10), FUZZ_ARTIFACTS, FUZZ_NICE (default 19),
# FUZZ_KEEP_CORPUS=1 keeps the grown corpus (its directory is printed), ARMADA_FUZZ_REACHABILITY=0
# skips the loader's reachability search (see tests/fuzz/fuzz_scenario.cpp).
set -euo pipefail
cd "$(dirname "$0")/.."

seconds="${1:-60}"
case "$seconds" in '' | *[!0-9]*) echo "fuzz: SECONDS must be a whole number, not '$seconds'" >&2; exit 2 ;; esac
jobs="${FUZZ_JOBS:-$(nproc)}"
max_len="${FUZZ_MAX_LEN:-16384}"
timeout_s="${FUZZ_TIMEOUT:-10}"
artifacts="${FUZZ_ARTIFACTS:-$PWD/build-fuzz/artifacts}"
nice_level="${FUZZ_NICE:-19}"
build=build-fuzz
target=armada_fuzz_scenario

bash deploy/setup.sh  # cmake, ninja and the libraries the configure step looks for
# clang and its runtime libraries (libFuzzer, ASan, UBSan).
probe='extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }'
if ! command -v clang++ >/dev/null 2>&1 || ! echo "$probe" |
     clang++ -x c++ -fsanitize=fuzzer,address,undefined - -o /dev/null >/dev/null 2>&1; then
  sudo_cmd=()
  if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi
  echo "fuzz: installing clang and libclang-rt-dev"
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends \
    clang libclang-rt-dev
fi

cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DARMADA_FUZZ=ON >/dev/null
start=$(date +%s)
nice -n "$nice_level" cmake --build "$build" -j "$jobs" --target "$target"
echo "fuzz: build took $(($(date +%s) - start)) s"

corpus=$(mktemp -d "${TMPDIR:-/tmp}/armada-fuzz-corpus.XXXXXX")
log="$corpus.log"
if [ "${FUZZ_KEEP_CORPUS:-0}" = 1 ]; then
  echo "fuzz: corpus in $corpus"
else
  trap 'rm -rf "$corpus" "$log"' EXIT
fi
# Seeds: every scenario file (scenarios/ and its subfolders, e.g. faults/), but not the sweep
# definitions in scenarios/sweeps/, which are another message.
seeds=0
while IFS= read -r -d '' file; do
  rel="${file#scenarios/}"
  cp "$file" "$corpus/${rel//\//_}"
  seeds=$((seeds + 1))
done < <(find scenarios -name '*.txtpb' -not -path 'scenarios/sweeps/*' -print0)
mkdir -p "$artifacts"

echo "fuzz: running $target for $seconds s ($seeds seeds in $corpus, max_len $max_len)"
set +e
nice -n "$nice_level" "$build/tests/fuzz/$target" "$corpus" \
  -dict=tests/fuzz/scenario.dict \
  -max_total_time="$seconds" -max_len="$max_len" -timeout="$timeout_s" \
  -artifact_prefix="$artifacts/" -print_final_stats=1 2>&1 | tee "$log"
status=${PIPESTATUS[0]}  # the fuzzer's, not tee's
set -e

execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
echo "fuzz: ${execs:-?} executions in $seconds s (${rate:-?} exec/s), corpus $(ls "$corpus" | wc -l) inputs"
if [ "$status" -ne 0 ]; then
  echo "fuzz: FAILED (exit $status): see the report above; the input is in $artifacts/" >&2
  exit "$status"
fi
echo "fuzz: no crash found"
