#!/usr/bin/env bash
# Regenerates the paper's Figs. 2-6 for Cases 1-3: runs each case in armada sim, draws it with
# armada report, and copies the figures docs/paper-reproduction.md shows into docs/figures/.
# Usage: deploy/paper-figures.sh [BUILD_DIR]   (default build/; the runs stay in out/paper/)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
armada="$build/armada"
[ -x "$armada" ] || { echo "paper-figures: $armada not found: build first (deploy/build.sh)" >&2; exit 2; }
mkdir -p docs/figures
for case in 1 2 3; do
  run=out/paper/case$case
  echo "paper-figures: Case $case"
  # A case that does not converge is still drawn (that is what the figures would show).
  "$armada" sim "scenarios/paper-case$case.txtpb" --out "$run" --quiet || [ $? -eq 1 ]
  "$armada" report "$run" --quiet
  for figure in trajectories distance_errors joints lemma energy; do
    if [ -f "$run/report/$figure.png" ]; then
      cp "$run/report/$figure.png" "docs/figures/case$case-$figure.png"
    fi
  done
done
echo "paper-figures: wrote docs/figures/ (reports with every figure in out/paper/case*/report/report.html)"
