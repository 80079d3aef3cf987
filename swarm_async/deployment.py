"""Plain facts of a deployment that the command line and the agents share: UAV id sets
written ``1,2,5-9``, the router's default listen endpoint, the startup timeout.

Pure: no asyncio, no transport (the front layer reads these to build its options without
loading the agents)."""

from __future__ import annotations

__all__ = ["DEFAULT_ROUTER_LISTEN", "DEFAULT_STARTUP_TIMEOUT_S", "parse_ids"]

#: the Zenoh endpoint ``swarm-async router`` listens on unless ``--listen`` says otherwise
DEFAULT_ROUTER_LISTEN = "tcp/0.0.0.0:7447"
#: default bound on the world's wait for every UAV to be alive (and for a restarted one), s;
#: a ``uav`` process waits as long for a world
DEFAULT_STARTUP_TIMEOUT_S = 60.0


def parse_ids(text: str) -> list[int]:
    """``"1,2,5-9"`` -> ``[1, 2, 5, 6, 7, 8, 9]`` (sorted, no repeats); ValueError naming
    the bad part."""
    ids: set[int] = set()
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"--ids: {part!r} is not an id or a range like 5-9") from None
        if a < 1 or b < a:
            raise ValueError(f"--ids: {part!r} is not an id >= 1 or a range low-high")
        ids.update(range(a, b + 1))
    if not ids:
        raise ValueError("--ids: no UAV id given")
    return sorted(ids)
