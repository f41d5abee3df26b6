#!/usr/bin/env bash
# The soak test of docs/operations.md: a real-time run under --respawn while a seeded random
# schedule kills (kill -9) and freezes (SIGSTOP, SIGCONT) its agents, coordinator, plant and
# recorder; then checks it completed and converged, every step once, the record readable and
# nothing left running. Builds armada if needed; options pass through to deploy/soak.py:
#   deploy/soak.sh [--minutes M] [--seed S] [--scenario FILE] [--hosts FILE] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x build/armada ] || bash deploy/build.sh
exec python3 deploy/soak.py "$@"
