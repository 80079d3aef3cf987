#!/usr/bin/env bash
# Hard safety on generated scenarios (issue 18): the three cells of the acceptance,
# each seed flying its own drawn scenario (swarm-async generate --seed S), hard mode.
#   SEEDS=1000 NRANGE=3-20 bash bench/generated_safety.sh runs/generated
#   CHUNK=25 SEEDS=1000 JOBS=2 EXTRA="--duration 160" bash bench/generated_safety.sh runs/gen
#     (the evidence sweeps of docs/results.md: 25 seeds of each cell in turn, in folders
#     runs/gen/chunkF, so a stopped sweep still covers every cell; run it again to go on)
# Then: python bench/generated_table.py runs/gen (the table) and
#       python bench/safety_classify.py runs/gen/*/* (the failing runs by class).
# Resumable: every sweep runs with --resume.
set -euo pipefail
OUT=${1:-runs/generated}
SEEDS=${SEEDS:-1000}
FIRST=${FIRST:-1}
NRANGE=${NRANGE:-3-20}
JOBS=${JOBS:-1}
EXTRA=${EXTRA:-}
CHUNK=${CHUNK:-}
mkdir -p "$OUT"
run() {  # folder, first seed, seeds, name, then sweep options
  local dir=$1 first=$2 seeds=$3 name=$4; shift 4
  mkdir -p "$dir"
  nice -n 10 swarm-async sweep --random-scenario --n-range "$NRANGE" --seeds "$seeds" \
    --first-seed "$first" --safety hard --jobs "$JOBS" --resume --out "$dir/$name" $EXTRA "$@" \
    > "$dir/$name.log" 2>&1
}
cells() {  # folder, first seed, seeds
  run "$@" nominal-delay2 --loss 0 --delay-ticks 2
  run "$@" bursty0.3-delay2 --loss 0.3 --burst-length 5 --delay-ticks 2
  run "$@" bursty0.5-delay4 --loss 0.5 --burst-length 5 --delay-ticks 4
}
if [ -z "$CHUNK" ]; then
  cells "$OUT" "$FIRST" "$SEEDS"
else
  last=$((FIRST + SEEDS - 1))
  for ((first = FIRST; first <= last; first += CHUNK)); do
    n=$((last - first + 1 < CHUNK ? last - first + 1 : CHUNK))
    cells "$OUT/chunk$first" "$first" "$n"
  done
fi
