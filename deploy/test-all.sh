#!/usr/bin/env bash
# Set-up, build with warnings as errors, and the whole test suite (what CI runs).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh -DARMADA_WERROR=ON
ctest --test-dir build --output-on-failure -j 2
