#!/usr/bin/env bash
# The hard-safety evidence of docs/results.md: Example III with its own obstacles and with 3
# random obstacles per run, loss {0, 0.1, 0.3, 0.5} x delay {0, 2, 4} ticks, Bernoulli and
# bursty (Gilbert-Elliott, mean burst 5 messages), hard and soft side by side.
#   SEEDS=100 bash bench/safety_evidence.sh runs/safety   # the full form: 100 runs per cell
#   SEEDS=3   bash bench/safety_evidence.sh runs/safety   # a short form
# then: python bench/safety_table.py runs/safety
# Resumable: run the same command again after a Ctrl-C and each sweep goes on where it
# stopped (sweep --resume). BACKEND=ray spreads the runs over a Ray cluster (RAY_ADDRESS);
# SHARD=I/N flies the I-th of N slices of every sweep (join with swarm-async sweep-merge);
# ONLY=random3-bursty runs only the sweeps whose folder name matches.
set -euo pipefail
out=${1:-runs/safety}
seeds=${SEEDS:-100}
jobs=${JOBS:-$(nproc)}
backend=${BACKEND:-processes}
only=${ONLY:-}
scenario=scenarios/paper_example3_obstacles.toml
common=(--safety hard,soft --seeds "$seeds" --jobs "$jobs" --backend "$backend" --resume)
[ -n "${SHARD:-}" ] && common+=(--shard "$SHARD")
mkdir -p "$out"
for field in scenario random3; do
  extra=()
  [ "$field" = random3 ] && extra=(--random-obstacles 3)
  if [ -z "$only" ] || [[ "$field-bernoulli" == *"$only"* ]]; then
    swarm-async sweep "$scenario" "${extra[@]}" "${common[@]}" \
      --loss 0,0.1,0.3,0.5 --delay-ticks 0,2,4 --out "$out/$field-bernoulli"
  fi
  if [ -z "$only" ] || [[ "$field-bursty" == *"$only"* ]]; then
    swarm-async sweep "$scenario" "${extra[@]}" "${common[@]}" \
      --loss 0.1,0.3,0.5 --delay-ticks 0,2,4 --burst-length 5 --out "$out/$field-bursty"
  fi
done
