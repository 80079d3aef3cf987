"""``python -m swarm_async.cli ARGS``: the same as ``swarm-async ARGS``."""

import sys

from swarm_async.cli.commands import main

sys.exit(main())
