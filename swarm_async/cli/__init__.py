"""The command line ``swarm-async`` (the front layer): :func:`main` is the entry point
(``swarm_async.cli:main``; ``python -m swarm_async.cli`` runs it too).

* :mod:`swarm_async.cli.parser` -- the argument parser, one sub-command per job;
* :mod:`swarm_async.cli.options` -- the options and the parsing of their values
  (``--fault`` specs, ``--ids`` sets, sweep grids);
* :mod:`swarm_async.cli.commands` -- :func:`main`: loads the scenario, builds the view and
  dispatches to the layer that runs the command;
* :mod:`swarm_async.cli.frame` -- the dashboard frame of a run at a given time (the README
  picture), ``python -m swarm_async.cli.frame``.
"""

from __future__ import annotations

from swarm_async.cli.commands import EXIT_BAD_INPUT, main
from swarm_async.cli.parser import build_parser

__all__ = ["EXIT_BAD_INPUT", "build_parser", "main"]
