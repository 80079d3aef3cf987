"""How ``launch`` splits the UAVs over processes by default (agents.launcher.default_groups)."""

from __future__ import annotations

import pytest

from agents.launcher import default_groups, uav_groups


def test_default_groups_spread_the_uavs_evenly_over_the_processes() -> None:
    ids = list(range(1, 51))
    groups = default_groups(ids, 2)
    assert groups == [ids[:25], ids[25:]]
    assert [len(g) for g in default_groups(list(range(1, 8)), 3)] == [3, 3, 1]


def test_default_groups_never_make_more_processes_than_uavs() -> None:
    assert default_groups([1, 2, 3], 8) == [[1], [2], [3]]


def test_a_uav_a_process_fault_names_gets_a_process_of_its_own() -> None:
    assert default_groups([1, 2, 3, 4, 5], 2, alone={3}) == [[1, 2], [4, 5], [3]]
    assert default_groups([1, 2], 2, alone={1, 2}) == [[1], [2]]


def test_default_groups_keep_every_uav_once_in_id_order_within_a_group() -> None:
    ids = list(range(1, 1001))
    groups = default_groups(ids, 2, alone={7, 500})
    flat = sorted(i for g in groups for i in g)
    assert flat == ids
    assert all(g == sorted(g) for g in groups)


@pytest.mark.parametrize("bad", [0, -1, True, 1.5])
def test_a_bad_process_count_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="processes"):
        default_groups([1, 2], bad)  # type: ignore[arg-type]


def test_an_explicit_ids_per_process_is_kept() -> None:
    assert uav_groups([1, 2, 3, 4, 5], 2) == [[1, 2], [3, 4], [5]]


def test_group_names_stay_short_for_a_thousand_uavs() -> None:
    from agents.hosts import parse_ids
    from agents.launcher import group_name, ids_text

    assert group_name([3]) == "uav-3" and group_name([1, 2]) == "uav-1,2"
    assert group_name(list(range(1, 501))) == "uav-1-500"
    assert ids_text([1, 2, 3, 4, 7, 9, 10]) == "1-4,7,9,10"
    for ids in ([5], [1, 2], list(range(1, 1001)), [1, 3, 4, 5, 8]):
        assert parse_ids(ids_text(ids)) == ids  # the child's --ids reads it back
