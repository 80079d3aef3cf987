"""The view of a run: the terminal dashboard (:mod:`swarm_async.view.dashboard`), the live
Foxglove stream (:mod:`swarm_async.view.foxglove_live`) and :class:`ViewOptions`, what the
command line hands the runners (:mod:`swarm_async.view.run_view`).

Its own layer: it reads the world's snapshot and the scene (pure ``swarm_async`` models) and
imports nothing of ``agents/`` or ``transport/``; ``agents/`` imports nothing of it (a runner
takes the view as a parameter). The front layer (``swarm_async/cli``) builds it."""
