#!/usr/bin/env bash
# Builds everything with AddressSanitizer and UndefinedBehaviorSanitizer (ARMADA_SANITIZE=ON) into
# build-asan/ and runs the whole test suite there. gcc is fine; so is clang
# (-DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang as arguments).
#   deploy/sanitize.sh [extra cmake configure arguments]
# Environment: SANITIZE_JOBS (build parallelism, default nproc), SANITIZE_NICE (default 0).
# Expect the build and the suite to take several times as long as the plain ones.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/setup.sh

build=build-asan
jobs="${SANITIZE_JOBS:-$(nproc)}"
nice_level="${SANITIZE_NICE:-0}"

cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DARMADA_SANITIZE=ON "$@" >/dev/null
start=$(date +%s)
nice -n "$nice_level" cmake --build "$build" -j "$jobs"
echo "sanitize: build took $(($(date +%s) - start)) s"

# The test binaries start armada's processes, which inherit these, so a report in a child
# fails the child too (its log is printed with the failing test).
# - exitcode=86: armada's own exit codes are 0-3 (io/exit_codes.hpp) and a test that expects 1
#   ("not converged") must not mistake a sanitizer report for it.
# - detect_leaks=1: LeakSanitizer works on this host (it needs ptrace), and Cyclone DDS and
#   protobuf leave nothing it reports at exit, so no suppressions are needed. Should a
#   third-party library start to, list it in tests/sanitizer/lsan.supp (only third-party
#   libraries, never armada code); the file is used when it exists.
asan_options=(
  exitcode=86
  halt_on_error=1
  abort_on_error=0
  detect_leaks=1
  check_initialization_order=1
  strict_string_checks=1
  print_summary=1
)
export ASAN_OPTIONS="$(IFS=:; echo "${asan_options[*]}")${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="exitcode=86:halt_on_error=1:print_stacktrace=1:print_summary=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
if [ -f tests/sanitizer/lsan.supp ]; then
  export LSAN_OPTIONS="suppressions=$PWD/tests/sanitizer/lsan.supp:print_suppressions=1${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
fi
echo "sanitize: ASAN_OPTIONS=$ASAN_OPTIONS"
echo "sanitize: UBSAN_OPTIONS=$UBSAN_OPTIONS"
start=$(date +%s)
status=0
ctest --test-dir "$build" --output-on-failure -j 2 || status=$?
echo "sanitize: tests took $(($(date +%s) - start)) s"
exit "$status"
