"""Placeholder: the CasADi backend of the FHOCP (``[mpc] solver = "sqp"``)."""

from __future__ import annotations

import importlib.util


def casadi_problem() -> str | None:
    """Why the ``sqp`` solver cannot run here (None: it can)."""
    if importlib.util.find_spec("casadi") is None:
        return "casadi (pip install casadi, the sqp extra), which is not installed"
    return None
