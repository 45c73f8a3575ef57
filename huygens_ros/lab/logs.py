"""A lab's photogate logs read strictly: every crossing time with the file and line it came from.

Two formats:

* CSV with a header naming the columns ``time`` and ``clock`` (in any order; other columns
  are ignored), one row per beam crossing: time in seconds from the start of the run
  (decimal, finite, >= 0) and the clock as ``N`` or ``clock_N`` (N = 1, 2, ...).
* One file per clock, one time a line, no header: the k-th such file is clock_k.

``#`` starts a comment (a whole line or the end of one); blank lines are skipped.  The
clocks may come in any order across one another (interleaved, one after the other, in
separate files), but within one file the times of one clock must not go back: a board
writes each channel in time order, so a time that goes back is a damaged line, not
something to sort away.  A clock's crossings from several files are merged in time order.
"""

from __future__ import annotations

import hashlib
import heapq
import os
import re
import stat
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from huygens_ros.errors import HuygensError

# Ten million crossings (about two months of two clocks); a bigger file is not a recording.
MAX_BYTES = 256 * 1024 * 1024
MAX_CLOCKS = 64
MAX_TIME = 9.2e9  # s: a bag stamps nanoseconds in 63 bits (292 years)
COMMENTS_KEPT = 20  # a file's first comment lines go into the bag's metadata
CSV, TIMES = "csv", "times"

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_CLOCK = re.compile(r"(?:clock_)?(\d+)")


class RecordingError(HuygensError):
    """A lab recording cannot be read: the message names the file (and line)."""


@dataclass
class SourceFile:
    """What one input file held, for the bag's metadata."""

    path: str
    format: str
    rows: int  # lines holding data (the CSV header too)
    crossings: int
    sha256: str
    comments: list[str] = field(default_factory=list)

    def record(self) -> dict[str, object]:
        return {"path": self.path, "format": self.format, "rows": self.rows,
                "crossings": self.crossings, "sha256": self.sha256, "comments": self.comments}


@dataclass
class Recording:
    """Crossing times (s, sorted) of clocks 1..N, and the files they came from."""

    times: dict[int, list[float]]
    sources: list[SourceFile]
    files: dict[int, list[str]] = field(default_factory=dict)  # clock -> files it is in

    @property
    def clocks(self) -> int:
        return len(self.times)


def _fail(path: Path, line: int | None, text: str) -> RecordingError:
    where = f"{path}:{line}" if line is not None else f"{path}"
    return RecordingError(f"{where}: {text}")


def _read_bytes(path: Path) -> bytes:
    """The file's bytes, refusing what is not a regular file of sane size (never blocks)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise _fail(path, None, "no such file") from None
    except IsADirectoryError:
        raise _fail(path, None, "is a directory, not a recording") from None
    except OSError as exc:
        raise _fail(path, None, f"cannot open: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise _fail(path, None, "is a directory, not a recording")
        if not stat.S_ISREG(st.st_mode):
            raise _fail(path, None, "is not a regular file (a FIFO, socket or device)")
        if st.st_size > MAX_BYTES:
            raise _fail(path, None, f"{st.st_size} bytes is more than a recording may hold "
                                    f"({MAX_BYTES // (1024 * 1024)} MiB)")
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = -1
            data = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise _fail(path, None, f"cannot read: {exc.strerror}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > MAX_BYTES:
        raise _fail(path, None, f"more than a recording may hold ({MAX_BYTES // (1024 * 1024)} "
                                "MiB)")
    return data


def _text_lines(path: Path, data: bytes) -> list[str]:
    if not data.strip():
        raise _fail(path, None, "is empty")
    nul = data.find(b"\0")
    if nul >= 0:
        raise _fail(path, data.count(b"\n", 0, nul) + 1, "not a text file (a NUL byte)")
    try:
        text = data.decode("utf-8-sig")  # a spreadsheet's byte-order mark is no data
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise _fail(path, line, "not a text file (not UTF-8)") from None
    return text.split("\n")


def _time(path: Path, line: int, text: str) -> float:
    if not _NUMBER.fullmatch(text):
        raise _fail(path, line, f"time {text[:40]!r} is not a number")
    t = float(text)
    if t - t != 0.0:
        raise _fail(path, line, f"time {text[:40]!r} is not finite")
    if t < 0.0:
        raise _fail(path, line, f"time {text[:40]!r} is negative (seconds from the start)")
    if t > MAX_TIME:
        raise _fail(path, line, f"time {text[:40]!r} is beyond {MAX_TIME:g} s (seconds from "
                                "the start)")
    return t


def _clock(path: Path, line: int, text: str) -> int:
    m = _CLOCK.fullmatch(text)
    k = int(m[1]) if m and len(m[1]) < 4 else 0
    if not 1 <= k <= MAX_CLOCKS:
        raise _fail(path, line, f"clock {text[:40]!r} is not N or clock_N with N in "
                                f"1..{MAX_CLOCKS}")
    return k


class _Series:
    """One clock's times from one file, checked to be in order as they are read."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.times: list[float] = []
        self.last_line = 0

    def add(self, t: float, line: int) -> None:
        if self.times and t < self.times[-1]:
            raise _fail(self.path, line, f"time {t!r} goes back from {self.times[-1]!r} (line "
                                         f"{self.last_line}); one clock's times must not go back")
        self.times.append(t)
        self.last_line = line


def _content(lines: list[str]) -> tuple[list[tuple[int, str]], list[str]]:
    """(line number, text without comment) of the lines that hold data; the comments."""
    rows: list[tuple[int, str]] = []
    comments: list[str] = []
    for number, raw in enumerate(lines, start=1):
        body, hash_, note = raw.partition("#")
        if hash_ and len(comments) < COMMENTS_KEPT and not body.strip():
            comments.append(note.strip())
        body = body.strip()
        if body:
            rows.append((number, body))
    return rows, comments


def _header(path: Path, line: int, text: str) -> tuple[int, int, int]:
    names = [c.strip().lower() for c in text.split(",")]
    if "time" not in names or "clock" not in names:
        raise _fail(path, line, f"no header naming the columns 'time,clock' (got {text[:60]!r})")
    return names.index("time"), names.index("clock"), len(names)


def _parse_csv(path: Path, rows: list[tuple[int, str]]) -> dict[int, _Series]:
    line0, head = rows[0]
    i_time, i_clock, width = _header(path, line0, head)
    series: dict[int, _Series] = {}
    for line, text in rows[1:]:
        cells = [c.strip() for c in text.split(",")]
        if len(cells) != width:
            raise _fail(path, line, f"{len(cells)} fields where the header has {width}")
        k = _clock(path, line, cells[i_clock])
        s = series.get(k)
        if s is None:
            s = series[k] = _Series(path)
        s.add(_time(path, line, cells[i_time]), line)
    return series


def _parse_times(path: Path, rows: list[tuple[int, str]]) -> _Series:
    s = _Series(path)
    for line, text in rows:
        s.add(_time(path, line, text), line)
    return s


def _is_time(text: str) -> bool:
    return bool(_NUMBER.fullmatch(text)) or bool(re.fullmatch(r"[+-]?(nan|inf\w*)", text, re.I))


def read(paths: Sequence[str | os.PathLike[str]]) -> Recording:
    """Every crossing of every file; RecordingError names the first bad file and line."""
    if not paths:
        raise RecordingError("no recording files given")
    seen: dict[tuple[int, int], Path] = {}
    per_clock: dict[int, list[list[float]]] = {}
    files: dict[int, list[str]] = {}
    sources: list[SourceFile] = []
    kinds: set[str] = set()
    time_files = 0
    for name in paths:
        path = Path(name)
        data = _read_bytes(path)
        st = os.stat(path)
        if (st.st_dev, st.st_ino) in seen:
            raise _fail(path, None, f"given twice (also as {seen[(st.st_dev, st.st_ino)]})")
        seen[(st.st_dev, st.st_ino)] = path
        rows, comments = _content(_text_lines(path, data))
        if not rows:
            raise _fail(path, None, "holds no crossings (only comments or blank lines)")
        kind = TIMES if _is_time(rows[0][1]) else CSV
        kinds.add(kind)
        if len(kinds) > 1:
            raise _fail(path, None, "mixes formats: give either CSV files (time,clock) or one "
                                    "file of times per clock")
        if kind == CSV:
            series = _parse_csv(path, rows)
        else:
            time_files += 1
            if time_files > MAX_CLOCKS:
                raise _fail(path, None, f"more than {MAX_CLOCKS} clocks")
            series = {time_files: _parse_times(path, rows)}
        count = sum(len(s.times) for s in series.values())
        if not count:
            raise _fail(path, None, "holds no crossings (a header only)")
        for k, s in series.items():
            per_clock.setdefault(k, []).append(s.times)
            files.setdefault(k, []).append(str(path))
        sources.append(SourceFile(str(path), kind, len(rows), count,
                                  hashlib.sha256(data).hexdigest(), comments))
    n = max(per_clock, default=0)
    missing = [k for k in range(1, n + 1) if k not in per_clock]
    if missing:
        raise _fail(Path(paths[-1]), None, f"clock_{missing[0]} has no crossings, but "
                                           f"clock_{n} has: clocks are numbered 1..N")
    if n < 2:
        raise _fail(Path(paths[-1]), None, "only clock_1 has crossings; a recording needs two "
                                           "clocks or more")
    times = {k: list(heapq.merge(*per_clock[k])) for k in range(1, n + 1)}
    return Recording(times, sources, files)
