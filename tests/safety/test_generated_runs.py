"""Hard safety on a generated scenario (issue 18): a four-UAV arrowhead drawn by the
generator (seed 3: apex UAV 1, wings 2 and 3 joined only to the apex, tail UAV 4 joined only
to the apex, so 2-3, 2-4 and 3-4 are no neighbours), one arc, one obstacle, a 2-tick delay:
every UAV hears every other UAV's predictions, keeps apart and out, one tracker every tick."""

from __future__ import annotations

import asyncio
from pathlib import Path

from agents.runner import run_single_process
from swarm_async.scenario import Scenario, load_scenario, with_overrides
from swarm_async.scenario_gen import HEADING_ON_DETOUR, SEPARATION_TIGHTENING_MPS, generate
from swarm_async.summary import RunSummary

DELAY_TICKS = 2


async def test_a_generated_arrowhead_hears_every_uav_and_keeps_apart(tmp_path: Path) -> None:
    drawn = generate(3, n_min=4, n_max=4, formation="arrowhead", arcs=1, obstacles=1)
    edges = {frozenset((e.a, e.b)) for e in drawn.formation.edges}
    assert frozenset((2, 3)) not in edges  # the wings are no neighbours of each other
    scenario = with_overrides(drawn, transport="memory", clock="lockstep",
                              delay_ticks=DELAY_TICKS, duration_s=130.0)
    async with asyncio.timeout(240):
        summary = (await run_single_process(scenario, tmp_path / "run")).summary
    assert summary.complete
    assert summary.min_separation_m is not None
    assert summary.min_separation_m >= scenario.mpc.separation_m
    assert summary.min_obstacle_clearance_m is None or summary.min_obstacle_clearance_m >= 0.0
    assert summary.ticks_without_single_tracker == 0
    others = len(scenario.uavs) - 1
    for uid, uav in summary.uavs.items():
        # a prediction from each of the 3 others every tick (neighbours or not), less the
        # first ticks the delay holds back
        assert uav.traffic.predictions_received >= others * (summary.ticks - DELAY_TICKS - 2), uid


#: generated draws kept as flown (the generator's arcs changed after they failed)
DRAWS = Path(__file__).parent / "generated"


async def _fly_draw(seed: int, name: str, duration_s: float, tmp_path: Path, timeout_s: float,
                   loss: float = 0.3) -> tuple[Scenario, RunSummary]:
    """Generated seed ``seed`` (drawn as ``name``, kept in ``DRAWS``) flown in memory,
    lockstep, in the sweep cell where it failed: bursty loss ``loss`` (mean burst 5; 0: no
    loss), a ``DELAY_TICKS`` delay."""
    drawn = load_scenario(DRAWS / f"{name}.toml")
    assert (drawn.run.name, drawn.run.seed) == (name, seed)
    scenario = with_overrides(drawn, transport="memory", clock="lockstep", loss=loss,
                              burst_length=5.0, delay_ticks=DELAY_TICKS, duration_s=duration_s)
    async with asyncio.timeout(timeout_s):
        summary = (await run_single_process(scenario, tmp_path / "run")).summary
    return scenario, summary


def assert_kept_apart_and_out(scenario: Scenario, summary: RunSummary) -> None:
    """The run completed, kept ``mpc.separation_m`` between every two UAVs, out of every
    obstacle's radius, and had one tracker at every tick."""
    assert summary.complete
    assert summary.min_separation_m is not None
    assert summary.min_separation_m >= scenario.mpc.separation_m
    assert summary.min_obstacle_clearance_m is not None
    assert summary.min_obstacle_clearance_m >= 0.0
    assert summary.ticks_without_single_tracker == 0


async def test_a_burst_that_loses_every_confirm_leaves_no_tick_without_a_tracker(
        tmp_path: Path) -> None:
    """The smallest generated scenario that lost its tracker (issue 18's sweep, bursty 0.3,
    2-tick delay: seed 2, `gen2-v5`, five UAVs in a V): the apex offers the lease of the
    first obstacle's detour to UAV 3 at tick 101 for [119, 141); UAV 3's ack commits it at
    tick 107 and all 12 confirms (ticks 107-118) are lost in one burst. Before the presumed
    commit (agents/coordination.py) UAV 3 never took the role and ticks 119-121 had no
    tracker; now it takes it at 119 and every tick has exactly one."""
    scenario, summary = await _fly_draw(2, "gen2-v5", 62.0, tmp_path, 120)
    assert summary.complete
    assert summary.ticks_without_single_tracker == 0
    assert [(s.from_uav, s.to_uav) for s in summary.tracker_switches] == [(1, 3)]


async def test_a_ring_squeezed_against_an_obstacle_keeps_its_separation(tmp_path: Path) -> None:
    """The smallest generated scenario that breached separation after the fixes above
    (issue 18's sweep, bursty 0.3, 2-tick delay: seed 64, `gen64-ring7`): UAV 6, north of
    the obstacle and kept south by UAV 5's stale keep-out, committed at tick 208 a plan that
    braked to 10.3 m/s, feasible only in a model that let the speed fall below v_min; the
    plant held 15 m/s, the backup was not flyable (1.4 m into the obstacle's keep-out), UAV 6
    fell back for 16 ticks publishing predictions at 5-10 m/s, and UAV 5, planning against
    them, came to 58.3 m of it at tick 224. The plans' rollout now saturates the speed as
    the plant does."""
    scenario, summary = await _fly_draw(64, "gen64-ring7", 115.0, tmp_path, 240)
    assert_kept_apart_and_out(scenario, summary)


async def test_a_fallback_keeps_out_of_a_uav_it_sees_before_a_stale_guess(tmp_path: Path) -> None:
    """The smallest generated scenario that breached separation after the speed band's fix
    (issue 18's sweep at N 3-20, bursty 0.3, 2-tick delay: seed 55, `gen55-ring17`): UAV 17,
    turning north round obstacle 2, had no feasible plan from tick 143: its backup broke only
    UAV 16's keep-out, a 5-tick-old prediction inflated by staleness to 108 m (and UAV 16's
    measured state, kept at the floor, was clear). The fallback ranked every candidate by
    its whole separation violation and flew the PSO's best, a metre less inside the guessed
    disc for each metre closer to UAV 1, which it could see; UAV 1, also infeasible from
    tick 149, did the same, and the two came to 56.6 m at tick 155. The fallback now ranks
    the violation of the keep-outs' floor before their inflation
    (swarm_async.safety.fallback_choice)."""
    scenario, summary = await _fly_draw(55, "gen55-ring17", 80.0, tmp_path, 240)
    assert summary.complete
    assert summary.safety.fallback_ticks > 0  # the squeeze still happens
    assert summary.min_separation_m is not None
    assert summary.min_separation_m >= scenario.mpc.separation_m


async def test_tightened_keepouts_keep_a_squeeze_at_an_obstacle_apart(tmp_path: Path) -> None:
    """The worst generated breach (issue 18's sweep on the final generator, bursty 0.3, 2-tick
    delay: seed 242, `gen242-tree14`): obstacle 1 stood on the tree's path; UAV 4, on the
    axis, slowed to v_min towards it while UAV 7, on the south wing, turned left across its
    front to take the north side with its slot. UAV 7 had no feasible plan from tick 128,
    UAV 4 from 131, and with the keep-outs as they were (no tightening) the two came to
    19.9 m at tick 141. The generator now draws ``separation_tightening_mps`` = 4 (no
    keep-out from another UAV below its floor + 4 m per second of lookahead): the two start
    keeping apart while a feasible way out exists (75.8 m)."""
    scenario, summary = await _fly_draw(242, "gen242-tree14", 75.0, tmp_path, 240)
    assert scenario.safety.separation_tightening_mps == SEPARATION_TIGHTENING_MPS > 0.0
    assert_kept_apart_and_out(scenario, summary)


async def test_two_detours_close_together_never_make_two_trackers(tmp_path: Path) -> None:
    """Two trackers with no loss (issue 18's sweep on the tightening, no loss, 2-tick delay:
    seed 114, `gen114-line_abreast7`): obstacles 2 and 1 stand 240 m apart on the path. The
    apex UAV 4 offered the first detour to UAV 5 for ticks [188, 224) and the second to UAV 3
    from tick 197; both were committed, and UAVs 5 and 3 both tracked for ticks 197-223. The
    default tracker now never leases ticks that another holder's lease may still take
    (agents.coordination.first_free_ticks): UAV 3's lease starts at 224, where UAV 5's ends."""
    scenario, summary = await _fly_draw(
        114, "gen114-line_abreast7", 120.0, tmp_path, 180, loss=0.0)
    assert_kept_apart_and_out(scenario, summary)
    assert [(s.from_uav, s.to_uav) for s in summary.tracker_switches] == [(4, 5), (5, 3), (3, 4)]


async def test_a_formation_translates_round_an_obstacle_instead_of_turning_with_its_arc(
        tmp_path: Path) -> None:
    """The squeeze the tightening left (issue 18's sweep on it, bursty 0.3, 2-tick delay:
    seed 169, `gen169-tree19`): UAV 1, apex and tracker, flew the detour arc round obstacle 1
    (radius R + dR = 148 m) and the tree of 19 UAVs, its slots up to 444 m to the side of
    the apex, turned with the arc's heading: the slot of UAV 9, abeam on the inner side,
    swung back, UAV 9 slowed to v_min while UAV 1 sped up to 29.8 m/s turning into it,
    neither had a feasible plan from ticks 211-212, and they came to 56.4 m at tick 225. A
    slot w to the side of a tracker on a 148 m arc must fly (1 -+ w / 148) times its speed,
    which no slot of a wide formation can. The generator now draws
    ``formation.heading_on_detour = "nominal"``: on a detour the formation keeps the heading
    of the path the detour replaced and translates with its tracker (88.4 m over 160 s)."""
    scenario, summary = await _fly_draw(169, "gen169-tree19", 115.0, tmp_path, 240)
    assert scenario.formation.heading_on_detour == HEADING_ON_DETOUR == "nominal"
    assert_kept_apart_and_out(scenario, summary)
