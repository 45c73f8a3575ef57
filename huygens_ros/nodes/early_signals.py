"""The first thing every node's script runs: a stop signal during its imports is noted.

A node's imports (rclpy, numpy, the messages) take about a second, and Python's default
Ctrl-C is a KeyboardInterrupt with a traceback wherever it lands.  From the script's first
line on, SIGINT and SIGTERM only set a flag: the node then ends at once, quietly, before
it is built, or through its own clean stop once run_node's handler has taken over.
Only the standard library here, so this costs nothing before the handler is in place.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable

caught: list[int] = []
_COMMON = "huygens_ros.nodes.common"


def _note(signum: int, _frame: object) -> None:
    caught.append(signum)
    # Between the imports and run_node's own handler: its flag, which its loop checks.
    stop = getattr(sys.modules.get(_COMMON), "_stop", None)
    if stop is not None:
        stop.set()


def catch() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _note)


def run(main: Callable[[], None]) -> None:
    """Run the node's main, unless a stop signal came while it was being imported."""
    if caught:
        sys.exit(0)
    main()
