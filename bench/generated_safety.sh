#!/usr/bin/env bash
# Hard safety on generated scenarios (issue 18): the three cells of the acceptance,
# each seed flying its own drawn scenario (swarm-async generate --seed S), hard mode.
#   SEEDS=1000 NRANGE=3-20 bash bench/generated_safety.sh runs/generated
# Then: python bench/safety_classify.py runs/generated/*  (the failing runs by class)
set -euo pipefail
OUT=${1:-runs/generated}
SEEDS=${SEEDS:-1000}
FIRST=${FIRST:-1}
NRANGE=${NRANGE:-3-20}
JOBS=${JOBS:-1}
EXTRA=${EXTRA:-}
mkdir -p "$OUT"
run() {  # name, then sweep options
  local name=$1; shift
  nice -n 10 swarm-async sweep --random-scenario --n-range "$NRANGE" --seeds "$SEEDS" \
    --first-seed "$FIRST" --safety hard --jobs "$JOBS" --out "$OUT/$name" $EXTRA "$@" \
    > "$OUT/$name.log" 2>&1
}
run nominal-delay2 --loss 0 --delay-ticks 2
run bursty0.3-delay2 --loss 0.3 --burst-length 5 --delay-ticks 2
run bursty0.5-delay4 --loss 0.5 --burst-length 5 --delay-ticks 4
