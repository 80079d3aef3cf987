#!/usr/bin/env bash
# Do two revisions write the same logs for the same seeds? For refactors that must not
# change behaviour: flies six fixed-seed lockstep runs in memory with each revision's code
# and compares them.
#   bash bench/same_logs.sh BASE [REV]     (REV default: the working tree)
# The runs: Example I (60 s); Example III at 20 % loss and a 1-tick delay; obstacle_on_path
# with on_event publishing; wedge5 (40 s) with a kill, a restart and a partition; generated
# seed 118 (a block of 7, hard mode, a handover at 33.5 s and fallbacks) for 60 s at bursty
# loss 0.5 and a 4-tick delay, the evidence sweeps' workload (stale plans, every UAV heard);
# block50 (20 s) with UAV 7 paused from 4 s to 7 s: 50 agents on the process's board
# (agents/receipts.py), one of them falling behind and leaving it.
# Compared: trajectory.csv and virtual_path.csv byte for byte; events.jsonl and
# summary.json as JSON, without the wall-clock fields (solve_ms; wall_time_s, join_wait_s,
# solve_time_ms, run_id). Exit 0 if all are the same, 1 otherwise (each difference named).
# The solver kernel is compiled in each tree before its runs; a lockstep wait that still
# ran out (agent_missed on a very loaded machine) makes a run differ: run again before
# concluding.
set -euo pipefail
base=${1:?usage: bash bench/same_logs.sh BASE [REV]}
rev=${2:-}
root=$(git rev-parse --show-toplevel)
work=$(mktemp -d)
trap 'git -C "$root" worktree remove --force "$work/base" >/dev/null 2>&1 || true;
      git -C "$root" worktree remove --force "$work/rev" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
git -C "$root" worktree add --quiet --detach "$work/base" "$base"
if [ -n "$rev" ]; then
  git -C "$root" worktree add --quiet --detach "$work/rev" "$rev"; tree=$work/rev
else
  tree=$root
fi

fly() {  # fly CODE_TREE OUT_DIR
  local code=$1 out=$2
  # compile (or load) the solver kernel first, so no lockstep wait runs out on it
  (cd "$code" && PYTHONPATH="$code" python -c \
     "from swarm_async.kernel import warm_up; warm_up()" 2>/dev/null) || true
  run() { (cd "$code" && PYTHONPATH="$code" python -m swarm_async.cli run "$@" \
             --transport memory --clock lockstep --no-dashboard >/dev/null); }
  # and a 2-second throwaway run: every compiled helper of the tick path compiled (or loaded)
  # before the compared runs, whatever the revision's warm_up covers
  run scenarios/paper_example1.toml --duration 2 --out "$out/warm" || true
  run scenarios/paper_example1.toml --duration 60 --out "$out/ex1"
  run scenarios/paper_example3_obstacles.toml --loss 0.2 --delay-ticks 1 --out "$out/ex3"
  run scenarios/obstacle_on_path.toml --publish on_event --out "$out/oop"
  run scenarios/wedge5.toml --duration 40 --fault "kind=kill,uav=3,at_s=10" \
      --fault "kind=restart,uav=3,at_s=20" --fault "kind=partition,uavs=1,at_s=25,duration_s=5" \
      --out "$out/wedge"
  (cd "$code" && PYTHONPATH="$code" python -m swarm_async.cli generate --seed 118 --n-min 3 \
     --n-max 20 --out "$out/gen118.toml" >/dev/null)
  run "$out/gen118.toml" --duration 60 --loss 0.5 --burst-length 5 --delay-ticks 4 --out "$out/gen"
  run scenarios/block50.toml --duration 20 --fault "kind=pause,uav=7,at_s=4,duration_s=3" \
      --out "$out/block"
}
fly "$work/base" "$work/a"
fly "$tree" "$work/b"

python3 - "$work/a" "$work/b" <<'PY'
import json, sys
from pathlib import Path
a_root, b_root = map(Path, sys.argv[1:])
WALL_SUMMARY = ("wall_time_s", "join_wait_s", "solve_time_ms", "run_id")
def events(d):
    out = []
    for line in (d / "events.jsonl").read_text().splitlines():
        e = json.loads(line); e.pop("solve_ms", None); out.append(e)
    return out
def summary(d):
    s = json.loads((d / "summary.json").read_text())
    return {k: v for k, v in s.items() if k not in WALL_SUMMARY}
problems = []
for run in ("ex1", "ex3", "oop", "wedge", "gen", "block"):
    a, b = a_root / run, b_root / run
    for name in ("trajectory.csv", "virtual_path.csv"):
        if (a / name).read_bytes() != (b / name).read_bytes():
            problems.append(f"{run}/{name} differs")
    ea, eb = events(a), events(b)
    if ea != eb:
        first = next((i for i, (x, y) in enumerate(zip(ea, eb)) if x != y), min(len(ea), len(eb)))
        problems.append(f"{run}/events.jsonl differs from line {first + 1}")
    sa, sb = summary(a), summary(b)
    if sa != sb:
        keys = sorted(k for k in set(sa) | set(sb) if sa.get(k) != sb.get(k))
        problems.append(f"{run}/summary.json differs in {keys}")
for p in problems:
    print(p)
print("same logs" if not problems else f"{len(problems)} difference(s)")
sys.exit(1 if problems else 0)
PY
