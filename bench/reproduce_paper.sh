#!/usr/bin/env bash
# Regenerates every number of docs/results.md (about 17 min on 2 cores):
# compare (5 seeds) on each paper scenario and the five-UAV wedge, plus one run + report per
# scenario for figures.
set -euo pipefail
out=${1:-runs/paper}
mkdir -p "$out"
for s in paper_example1 paper_example2_case_a paper_example2_case_b paper_example2_case_c \
         paper_example2_case_d paper_example3_obstacles wedge5; do
  swarm-async compare "scenarios/$s.toml" --seeds 5 --out "$out/compare-$s"
  swarm-async run "scenarios/$s.toml" --transport memory --no-dashboard --out "$out/run-$s"
  swarm-async report "$out/run-$s"
done
python bench/results_table.py "$out"
# under network stress (Example III), and the process-noise sweep (case A)
swarm-async sweep scenarios/paper_example3_obstacles.toml --seeds 3 --out "$out/sweep-example3"
swarm-async sweep scenarios/paper_example3_obstacles.toml --seeds 3 --loss 0.1,0.3,0.5 \
  --delay-ticks 0,2 --burst-length 5 --out "$out/sweep-example3-bursty"
python bench/noise_sweep.py --seeds 3
