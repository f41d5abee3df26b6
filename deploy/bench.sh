#!/usr/bin/env bash
# The benchmark of docs/performance.md: builds armada if needed, then deploy/bench.py (options
# pass through: --quick, --compare BUILD_DIR, --realtime-duration S, --json FILE).
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x build/armada ] || bash deploy/build.sh
exec python3 deploy/bench.py "$@"
