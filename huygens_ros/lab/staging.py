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
        _COMMAND.renaming = True
        try:
            os.rename(inner, out)
            _COMMAND.written.append(out)
        finally:
            _COMMAND.renaming = False
        if _COMMAND.held:
            _COMMAND.held = False
            raise KeyboardInterrupt
    except OSError as exc:
        raise error(f"{out}: cannot write it: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class _Command:
    """The running command's outputs put in place so far, and an interrupt that came while
    one was being renamed: held until the rename and its record are both done, so what the
    command says it left is what is there."""

    def __init__(self) -> None:
        self.written: list[Path] = []
        self.renaming = False
        self.held = False


_COMMAND = _Command()


def _interrupt(signum: int, _frame: object) -> None:
    if _COMMAND.renaming:
        _COMMAND.held = True
        return
    raise KeyboardInterrupt


def run_command(prog: str, work: Callable[[], T], *, interrupted: str,
                usage: tuple[type[HuygensError], ...] = ()) -> tuple[int, T | None]:
    """Run a command's work: (0, its result), or (the exit code, None) after one line on
    stderr: 2 for a `usage` error, 1 for another HuygensError, 130 on Ctrl-C.  A kill asks
    for the same clean exit as Ctrl-C, so a staged output is removed on either.
    `interrupted` says what an interrupt leaves when no output was yet in place."""
    previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, _interrupt)}
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not when ignored
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, _interrupt)
    _COMMAND.written.clear()
    try:
        return 0, work()
    except usage as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2, None
    except HuygensError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1, None
    except KeyboardInterrupt:
        if _COMMAND.written:
            left = ", ".join(str(p) for p in _COMMAND.written)
            print(f"{prog}: interrupted; {left} written whole", file=sys.stderr)
        else:
            print(f"{prog}: interrupted; {interrupted}", file=sys.stderr)
        return 130, None
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
