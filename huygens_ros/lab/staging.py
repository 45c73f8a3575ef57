"""Output directories written whole or not at all, and the commands that write them.

A command that writes a directory (a bag, a calibration, a comparison) builds it beside
its destination and renames it into place only when every file is written, so an error,
a full disk or a Ctrl-C never leaves a half-written one where the user looks.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

from huygens_ros.errors import HuygensError

T = TypeVar("T")


def check_out(out: Path, error: type[HuygensError]) -> None:
    """Refuse, as `error`, a destination that is not a new or an empty directory."""
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise error(f"{out}: exists and is not a directory; not overwriting")
    if out.is_dir() and any(out.iterdir()):
        raise error(f"{out}: directory exists and is not empty; not overwriting")


@contextmanager
def staged(out: Path, *, error: type[HuygensError], suffix: str, create: bool = True
           ) -> Iterator[Path]:
    """A directory named as `out` in a hidden one beside it, renamed to `out` if the block
    completes (same name: a bag names its files after its directory).  `create`: make it
    (else the block does, e.g. a bag writer); `suffix` names the hidden one for what is
    going on (".importing")."""
    check_out(out, error)
    parent = out.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=suffix, dir=parent))
    except OSError as exc:
        raise error(f"{out}: cannot create it: {exc.strerror}") from None
    try:
        inner = tmp / out.name
        if create:
            inner.mkdir()
        yield inner
        check_out(out, error)
        if out.is_dir():
            out.rmdir()
        os.rename(inner, out)
    except OSError as exc:
        raise error(f"{out}: cannot write it: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _interrupt(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def run_command(prog: str, work: Callable[[], T], *, interrupted: str,
                usage: tuple[type[HuygensError], ...] = ()) -> tuple[int, T | None]:
    """Run a command's work: (0, its result), or (the exit code, None) after one line on
    stderr: 2 for a `usage` error, 1 for another HuygensError, 130 on Ctrl-C.  A kill asks
    for the same clean exit as Ctrl-C, so a staged output is removed on either."""
    old = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return 0, work()
    except usage as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2, None
    except HuygensError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1, None
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; {interrupted}", file=sys.stderr)
        return 130, None
    finally:
        signal.signal(signal.SIGTERM, old)
