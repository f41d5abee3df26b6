#!/usr/bin/env bash
# Set-up, build, and the main job: the paper's Case 1 over DDS on this host (coordinator, plant
# and 4 agent processes, lockstep, with a recorder), its result printed; files in out/case1, its
# figures in out/case1/report (report.html).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
./build/armada run scenarios/paper-case1.txtpb --out out/case1 --csv-every 10 --record
./build/armada report out/case1
