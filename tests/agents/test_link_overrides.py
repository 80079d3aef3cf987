"""Per-link overrides of the scenario's network reach the impairment layer, link by link."""

from __future__ import annotations

import asyncio
from pathlib import Path

from agents.runner import impairment_policy, run_single_process
from swarm_async.scenario import load_scenario, parse_scenario
from transport.impairments import BernoulliLoss, GilbertElliottLoss

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper_example1.toml"


def with_network(network: dict, **run: float):
    data = load_scenario(SCENARIO).model_dump(mode="json")
    data["network"].update(network)
    data["run"].update(run)
    data["transport"]["kind"] = "memory"
    return parse_scenario(data)


def test_policy_takes_the_default_and_each_directed_override_on_top_of_it():
    scenario = with_network({
        "default": {"delay_ticks": 1, "loss": {"model": "bernoulli", "probability": 0.1}},
        "links": [
            {"sender": 1, "receiver": 2, "loss": {"model": "gilbert_elliott",
                                                  "p_good_to_bad": 0.1, "p_bad_to_good": 0.5}},
            {"sender": 3, "receiver": 2, "delay_ticks": 4, "jitter_ticks": 2},
        ],
    })
    policy = impairment_policy(scenario)
    assert policy.seed == scenario.run.seed
    assert policy.link(2, 1).delay_ticks == 1 and policy.link(2, 1).loss == BernoulliLoss(0.1)
    assert isinstance(policy.link(1, 2).loss, GilbertElliottLoss)
    assert policy.link(1, 2).delay_ticks == 1  # left out of the override: the default's
    assert policy.link(2, 3) == policy.link(2, 1)  # not overridden: the default
    assert (policy.link(3, 2).delay_ticks, policy.link(3, 2).jitter_ticks) == (4, 2)
    assert policy.link(3, 2).loss == BernoulliLoss(0.1)


def test_resolved_links_survive_a_dump_and_reload():
    """The launcher hands each process a JSON dump: inheritance must not be applied twice
    or lost (a link that sets no loss keeps the default's; one that sets loss 0 keeps 0)."""
    scenario = with_network({
        "default": {"delay_ticks": 2, "loss": {"model": "bernoulli", "probability": 0.3}},
        "links": [
            {"sender": 1, "receiver": 2, "loss": {"model": "bernoulli", "probability": 0.0}},
            {"sender": 2, "receiver": 1, "jitter_ticks": 1},
        ],
    })
    again = parse_scenario(scenario.model_dump(mode="json"))
    assert again == scenario
    policy = impairment_policy(again)
    assert (policy.link(1, 2).delay_ticks, policy.link(1, 2).loss) == (2, BernoulliLoss(0.0))
    assert (policy.link(2, 1).delay_ticks, policy.link(2, 1).jitter_ticks) == (2, 1)
    assert policy.link(2, 1).loss == BernoulliLoss(0.3)


async def test_a_dead_directed_link_silences_only_that_direction(tmp_path):
    scenario = with_network(
        {"links": [{"sender": 1, "receiver": 2, "loss": {"model": "bernoulli", "probability": 1.0}}]},
        duration_s=20.0,
    )
    async with asyncio.timeout(120):
        outcome = await run_single_process(scenario, tmp_path / "run")
    uavs = outcome.summary.uavs
    ticks = outcome.summary.ticks
    # UAV 2 hears only UAV 3 (one tick of delay: ticks - 1 messages), all of UAV 1's are lost
    assert uavs["2"].messages.received == ticks - 1
    assert uavs["2"].messages.dropped >= ticks - 2
    # the reverse direction 2 -> 1 is intact: UAV 1 hears UAV 2 and UAV 3 (every UAV hears
    # every other UAV, not only its neighbours: 0a6b1a7)
    assert uavs["1"].messages.received == 2 * (ticks - 1)
    assert uavs["1"].messages.dropped == 0
