"""Liveliness roles of agent incarnations: ``uav-3`` (first start), ``uav-3-2`` (its second
restart). The agent declares its role, the world parses it (:mod:`agents.join` explains
incarnations)."""

from __future__ import annotations

__all__ = ["agent_role", "parse_agent_role"]


def agent_role(uav: int, incarnation: int = 0) -> str:
    """Liveliness role of one agent incarnation: ``uav-3`` (first start), ``uav-3-2``."""
    return f"uav-{uav}" if incarnation == 0 else f"uav-{uav}-{incarnation}"


def parse_agent_role(role: str) -> tuple[int, int] | None:
    """Inverse of :func:`agent_role`: ``(uav, incarnation)``, or None if not an agent role."""
    parts = role.split("-")
    if parts[0] != "uav" or len(parts) not in (2, 3):
        return None
    if not all(p.isascii() and p.isdigit() for p in parts[1:]):
        return None
    return int(parts[1]), int(parts[2]) if len(parts) == 3 else 0
