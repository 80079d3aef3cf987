#!/usr/bin/env bash
# The hard-safety evidence of docs/results.md: Example III with its own obstacles and with 3
# random obstacles per run, loss {0, 0.1, 0.3, 0.5} x delay {0, 2, 4} ticks, Bernoulli and
# bursty (Gilbert-Elliott, mean burst 5 messages), hard and soft side by side.
#   SEEDS=100 bash bench/safety_evidence.sh runs/safety   # the full form: 100 runs per cell
#   SEEDS=3   bash bench/safety_evidence.sh runs/safety   # a short form
# then: python bench/safety_table.py runs/safety
set -euo pipefail
out=${1:-runs/safety}
seeds=${SEEDS:-100}
jobs=${JOBS:-$(nproc)}
scenario=scenarios/paper_example3_obstacles.toml
mkdir -p "$out"
for field in scenario random3; do
  extra=()
  [ "$field" = random3 ] && extra=(--random-obstacles 3)
  swarm-async sweep "$scenario" "${extra[@]}" --safety hard,soft --seeds "$seeds" --jobs "$jobs" \
    --loss 0,0.1,0.3,0.5 --delay-ticks 0,2,4 --out "$out/$field-bernoulli"
  swarm-async sweep "$scenario" "${extra[@]}" --safety hard,soft --seeds "$seeds" --jobs "$jobs" \
    --loss 0.1,0.3,0.5 --delay-ticks 0,2,4 --burst-length 5 --out "$out/$field-bursty"
done
