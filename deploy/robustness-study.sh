#!/usr/bin/env bash
# Reproduces every number of docs/robustness.md: the delay analysis of Cases 1–3 and the sweeps
# in scenarios/sweeps/, into out/robustness/. Needs a build (deploy/build.sh). ~10 min on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
out=out/robustness
mkdir -p "$out"
for c in 1 2 3; do
  ./build/armada analyze "scenarios/paper-case$c.txtpb" --delay --max-neighbour-delay 300 > "$out/case$c-delay-analysis.txt" || true
  for study in neighbour-delay neighbour-loss plant-delay plant-loss; do
    ./build/armada sweep "scenarios/sweeps/case$c-$study.txtpb" --out "$out/case$c-$study" --quiet
  done
done
# One line per (case, study, grid point): converged runs / runs, mean settle time of those.
for f in "$out"/case*/results.csv; do
  name=$(basename "$(dirname "$f")")
  awk -F, -v name="$name" 'NR == 1 { p1 = $2; p2 = $3; next }
    { k = $2 "," $3; n[k]++; if ($5 == "converged") { c[k]++; s[k] += $6 } }
    END { for (k in n) { split(k, v, ","); printf "%s %s=%s %s=%s converged %d/%d settle %s\n", name, p1, v[1], p2, v[2], c[k], n[k], (c[k] ? sprintf("%.2f s", s[k] / c[k]) : "-") } }' "$f" | sort -t= -k2,2g
done | tee "$out/summary.txt"
grep -h -A3 "delay stability" "$out"/case*-delay-analysis.txt
