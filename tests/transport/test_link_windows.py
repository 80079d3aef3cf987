"""Time-windowed link overrides of the impairment layer: a ``cut`` window (a partition) and
a ``hold`` window (a stalled transport), by simulated tick, over the real memory bus."""

from __future__ import annotations

import asyncio

import pytest

from tests.transport.test_impairments import delays, run_links
from transport.impairments import BernoulliLoss, ImpairmentPolicy, LinkImpairment, LinkWindow


async def test_a_cut_window_loses_exactly_the_messages_sent_inside_it() -> None:
    cut = LinkWindow(10, 20, frozenset({(1, 0)}), "cut")
    async with asyncio.timeout(5):
        log, rx = await run_links(ImpairmentPolicy(seed=1, windows=(cut,)), 40, senders=(1, 2))
    from_1 = sorted(t for _, s, t in log if s == 1)
    assert from_1 == [t for t in range(40) if not 10 <= t < 20]
    assert sorted(t for _, s, t in log if s == 2) == list(range(40))  # other link untouched
    assert rx.counters[1].lost == 10 and rx.counters[2].lost == 0
    assert rx.lost_sent_before(40) == 10


async def test_a_cut_keeps_the_random_streams_aligned() -> None:
    """Outside the window, a lossy link loses the same messages with or without the cut."""
    lossy = LinkImpairment(loss=BernoulliLoss(0.3))
    cut = LinkWindow(5, 15, frozenset({(1, 0)}), "cut")
    async with asyncio.timeout(5):
        plain, _ = await run_links(ImpairmentPolicy(seed=3, default=lossy), 40)
        with_cut, _ = await run_links(ImpairmentPolicy(seed=3, default=lossy, windows=(cut,)), 40)
    outside = [t for _, _, t in plain if not 5 <= t < 15]
    assert [t for _, _, t in with_cut] == outside


async def test_a_hold_window_releases_everything_due_inside_it_at_once_at_its_end() -> None:
    hold = LinkWindow(10, 16, frozenset({(1, 0)}), "hold")
    async with asyncio.timeout(5):
        log, rx = await run_links(ImpairmentPolicy(seed=1, windows=(hold,)), 30)
    assert sorted(t for _, _, t in log) == list(range(30))  # nothing lost
    at_end = [t for tick, _, t in log if tick == 16]
    assert at_end == [9, 10, 11, 12, 13, 14, 15]  # due at 10..16, released together, in order
    assert all(tick == t + 1 for tick, _, t in log if t not in at_end)
    assert max(delays(log)) == 7 and rx.counters[1].lost == 0


def test_window_parameters_are_checked() -> None:
    with pytest.raises(ValueError, match="before it starts"):
        LinkWindow(5, 4, frozenset())
    with pytest.raises(ValueError, match="action"):
        LinkWindow(1, 4, frozenset(), "drop")
    with pytest.raises(ValueError, match="LinkWindows"):
        ImpairmentPolicy(seed=0, windows=("cut",))  # type: ignore[arg-type]
