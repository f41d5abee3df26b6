#!/usr/bin/env bash
# Set-up, build, and the main job: the paper's Case 1, its result printed, files in out/case1.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
./build/armada sim scenarios/paper-case1.txtpb --out out/case1 --csv-every 10
