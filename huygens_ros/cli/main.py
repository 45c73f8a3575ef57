"""`huygens-rig`'s entry point.

The launcher's imports (numpy, the core, the bag code) take a few tenths of a second, and
Python's default Ctrl-C is a KeyboardInterrupt with a traceback wherever it lands.  Until
the launcher is loaded, a stop signal ends it quietly with 128 + the signal's number: it
has started nothing yet.
"""

from __future__ import annotations

import signal
import sys

_STOPS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _quit(signum: int, _frame: object) -> None:
    raise SystemExit(128 + signum)


def main() -> int:
    previous = {s: signal.signal(s, _quit) for s in _STOPS}
    from huygens_ros.cli.rig import main as rig_main

    for s, handler in previous.items():
        signal.signal(s, handler)
    return rig_main()


if __name__ == "__main__":
    sys.exit(main())
