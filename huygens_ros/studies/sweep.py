"""Sweeps of independent tasks: where they run (a process pool or a Dask cluster) and the
journal that lets an interrupted sweep resume.

A task is a top-level function with plain arguments, so it pickles by reference and runs
unchanged in a pool worker or a Dask worker.  A runner yields ``(index, result)`` as tasks
finish, in whatever order they finish; :func:`run_sweep` writes each result to the journal
the moment it arrives and returns the results in task order, so what a sweep writes does
not depend on the runner or on the order of completion.

The journal is JSON lines: a header describing the sweep, then one ``{"cell": i, "row":
{...}}`` line per finished task, flushed as it is written.  Python floats survive JSON
exactly (shortest repr), so a resumed row is the row that was computed.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import logging
import math
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import IO, TYPE_CHECKING, Any, Protocol

from huygens_ros.errors import HuygensError

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

Task = tuple[Callable[..., Any], tuple[object, ...]]
Row = dict[str, object]

# Exceptions a task raises are retried this many times on a Dask cluster; a worker lost
# while running a task is handled by the scheduler itself (its allowed-failures setting),
# which resubmits the task elsewhere.
DASK_RETRIES = 2
CONNECT_TIMEOUT = 10.0
BATCHES_PER_THREAD = 32
# Our LocalCluster's workers run nothing but cells: no sampling profiler (a thread taking
# stacks every few milliseconds) and glibc's own trimming instead of Dask's aggressive
# one (which returns and refaults the pages of every run's arrays); together a few per
# cent of a cell's CPU.  A cluster given with --scheduler keeps its owner's settings.
LOCAL_WORKER_CONFIG: dict[str, object] = {
    "distributed.worker.profile.enabled": False,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}


class SweepError(HuygensError):
    """A sweep cannot start or resume: unreachable scheduler, foreign or damaged journal."""


class Runner(Protocol):
    """Where a sweep's tasks run."""

    label: str

    def unordered(self, tasks: Sequence[Task]) -> Iterator[tuple[int, Any]]:
        """Run all tasks; yield (index into tasks, result) as each finishes."""
        ...

    def close(self) -> None: ...


# -- the process pool -----------------------------------------------------------------------


def _pool_worker_init() -> None:
    # Ctrl-C in a terminal reaches the whole process group: the parent handles it (keeps
    # the journal, shuts the pool down); a worker must neither print a traceback nor outlive
    # a parent that was killed outright.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        pr_set_pdeathsig = 1
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)


class PoolRunner:
    """A ProcessPoolExecutor of `workers` processes."""

    def __init__(self, *, workers: int) -> None:
        self.label = f"process pool ({workers} processes)"
        self._pool = ProcessPoolExecutor(max_workers=workers, initializer=_pool_worker_init)

    def unordered(self, tasks: Sequence[Task]) -> Iterator[tuple[int, Any]]:
        futures: dict[Future[Any], int] = {
            self._pool.submit(fn, *args): k for k, (fn, args) in enumerate(tasks)
        }
        try:
            for fut in as_completed(futures):
                yield futures.pop(fut), fut.result()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


# -- a Dask cluster ---------------------------------------------------------------------------


class DaskRunner:
    """Futures of a dask.distributed Client; `cluster` is closed with it if we started it."""

    def __init__(self, client: Client, *, cluster: LocalCluster | None, label: str) -> None:
        self.client = client
        self.cluster = cluster
        self.label = label

    def unordered(self, tasks: Sequence[Task]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed as dask_completed

        run = uuid.uuid4().hex[:12]  # keys unique per sweep: never reuse another's results
        members: dict[str, range] = {}
        futures = []
        for start, stop in _runs_of_same_function(tasks):
            # Batched per function: a few slow tasks of another kind (the lock map's
            # boundary curve) must not all land in one batch on one worker.
            fn, size = tasks[start][0], self._batch_size(stop - start)
            spans = [range(k, min(k + size, stop)) for k in range(start, stop, size)]
            keys = [f"{fn.__name__}-{run}-{span.start}" for span in spans]
            arglists = [[tasks[k][1] for k in span] for span in spans]
            futures += self.client.map(
                run_batch, [fn] * len(spans), arglists, key=keys, retries=DASK_RETRIES, pure=False
            )
            members.update(zip(keys, spans, strict=True))
        pending = dask_completed(futures, with_results=True)  # type: ignore[no-untyped-call]
        del futures  # a result leaves the cluster's memory as soon as we hold it
        try:
            for batch in pending.batches():  # type: ignore[no-untyped-call]
                for fut, results in batch:
                    yield from zip(members.pop(fut.key), results, strict=True)
        except ImportError as exc:
            # A worker of the user's cluster without this package (or another version).
            raise SweepError(f"{self.label}: a worker cannot import {exc.name or exc}: "
                             "install huygens_ros there") from None
        finally:
            pending.clear()  # type: ignore[no-untyped-call]

    def _batch_size(self, count: int) -> int:
        # Cells of a few tens of milliseconds cost a Dask worker a good part of that again in
        # messages; batches of them cost it nothing noticeable, while ~BATCHES_PER_THREAD of
        # them per thread keep the load balanced and bound what a lost worker takes along.
        threads = max(1, sum(self.client.nthreads().values()))  # type: ignore[no-untyped-call]
        return max(1, math.ceil(count / (BATCHES_PER_THREAD * threads)))

    def close(self) -> None:
        with contextlib.suppress(OSError, RuntimeError, TimeoutError):
            self.client.close()  # type: ignore[no-untyped-call]
        if self.cluster is not None:
            with contextlib.suppress(OSError, RuntimeError, TimeoutError):
                self.cluster.close()


def run_batch(fn: Callable[..., Any], arglists: Sequence[tuple[object, ...]]) -> list[Any]:
    """Several tasks of one function as one (a top-level task: less per-task overhead)."""
    return [fn(*args) for args in arglists]


def _runs_of_same_function(tasks: Sequence[Task]) -> Iterator[tuple[int, int]]:
    """[start, stop) ranges of consecutive tasks with one function (one client.map each)."""
    start = 0
    for k in range(1, len(tasks) + 1):
        if k == len(tasks) or tasks[k][0] is not tasks[start][0]:
            if k > start:
                yield start, k
            start = k


def dask_setup(worker: object) -> None:
    """Dask's preload hook, run in each of our LocalCluster's worker processes (restarted
    ones too): like a pool worker, leave Ctrl-C to the sweep, which closes the cluster."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def local_cluster(*, workers: int) -> DaskRunner:
    """A LocalCluster of `workers` single-threaded processes on loopback, no dashboard."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set(LOCAL_WORKER_CONFIG):  # read as the nannies start, passed on
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            # No dashboard; the scheduler's small HTTP server (health, metrics) on a free
            # loopback port, not on 8787, which another cluster may hold.
            dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            # Errors of a task reach the sweep as its exception; what Dask logs besides
            # (a heartbeat that fails while Ctrl-C closes the cluster) is not the user's.
            silence_logs=logging.CRITICAL, preload=[__name__],
        )
    try:
        client = Client(cluster)  # type: ignore[no-untyped-call]
    except BaseException:
        cluster.close()
        raise
    return DaskRunner(client, cluster=cluster, label=f"LocalCluster ({workers} workers)")


def connect(address: str, *, timeout: float = CONNECT_TIMEOUT) -> DaskRunner:
    """A client of the user's scheduler at `address` (theirs: closing us leaves it running)."""
    from distributed import Client

    try:
        client = Client(address, timeout=timeout)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if isinstance(exc, OSError | TimeoutError):
            reason = f"no scheduler reachable within {timeout:g} s"
        raise SweepError(f"--scheduler {address}: {reason}") from None
    try:
        # A cluster without workers would take the tasks and never run them.
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        client.close()  # type: ignore[no-untyped-call]
        raise SweepError(f"--scheduler {address}: no worker joined within {timeout:g} s"
                         ) from exc
    return DaskRunner(client, cluster=None, label=f"Dask scheduler {address}")


def make_runner(scheduler: str | None, *, workers: int, timeout: float) -> Runner:
    """The pool (no scheduler), a LocalCluster ('local') or the cluster at an address."""
    if scheduler is None:
        return PoolRunner(workers=workers)
    if scheduler == "local":
        return local_cluster(workers=workers)
    return connect(scheduler, timeout=timeout)


# -- the journal ------------------------------------------------------------------------------


def _plain(value: object) -> object:
    # numpy scalars (a bool_ from a comparison, a float64 from a mean) as Python ones.
    item = getattr(value, "item", None)
    if callable(item):
        return item()
    raise TypeError(f"not JSON serializable: {value!r}")


class Journal:
    """Finished rows of one sweep, appended and flushed as they come (see the module doc).

    The file is created with the first row, so a sweep that fails to start leaves none.
    """

    def __init__(self, path: str, header: dict[str, object], *, exists: bool) -> None:
        self.path = path
        self.header = header
        self._exists = exists
        self._fh: IO[str] | None = None

    @classmethod
    def open(
        cls, path: str, header: dict[str, object], *, cells: int
    ) -> tuple[Journal, dict[int, Row]]:
        """The journal at `path` (new, or the same sweep's) and the rows it already holds."""
        exists = os.path.exists(path)
        done = _read_journal(path, header, cells=cells) if exists else {}
        return cls(path, header, exists=exists), done

    def record(self, index: int, row: Row) -> None:
        if self._fh is None:
            self._fh = self._start()
        self._fh.write(json.dumps({"cell": index, "row": row}, default=_plain) + "\n")
        self._fh.flush()

    def _start(self) -> IO[str]:
        try:
            fh = open(self.path, "a" if self._exists else "w", encoding="utf-8")
        except OSError as exc:
            raise SweepError(f"{self.path}: cannot write it: {exc.strerror}") from None
        if not self._exists:
            fh.write(json.dumps({"journal": self.header}, default=_plain) + "\n")
        return fh

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def kept(self, *, cells: int) -> int:
        """The cells the file holds now, as a resume will count them.

        An interrupt can fall between a row reaching the file and the caller hearing of it,
        so after one the file, closed first, is the only true count.
        """
        self.close()
        if not os.path.exists(self.path):
            return 0
        return len(_read_journal(self.path, self.header, cells=cells))


def _read_journal(path: str, header: dict[str, object], *, cells: int) -> dict[int, Row]:
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise SweepError(f"{path}: cannot read it: {exc.strerror}") from None
    whole = data[: data.rfind(b"\n") + 1]
    if len(whole) < len(data):
        # The last line was cut by a kill mid-write: drop it, it is computed again.
        with open(path, "r+b") as fh:
            fh.truncate(len(whole))
    lines = whole.decode("utf-8", errors="replace").splitlines()
    first = _parse(path, 1, lines[0]) if lines else None
    if not isinstance(first, dict) or not isinstance(first.get("journal"), dict):
        raise SweepError(f"{path}: not a sweep journal (remove it or choose another --out)")
    _check_header(path, first["journal"], json.loads(json.dumps(header, default=_plain)))
    done: dict[int, Row] = {}
    for n, line in enumerate(lines[1:], start=2):
        entry = _parse(path, n, line)
        index = entry.get("cell") if isinstance(entry, dict) else None
        row = entry.get("row") if isinstance(entry, dict) else None
        if not isinstance(index, int) or not 0 <= index < cells or not isinstance(row, dict):
            raise SweepError(f"{path}: line {n} is not a cell of this sweep")
        done.setdefault(index, row)
    return done


def _parse(path: str, n: int, line: str) -> Any:
    try:
        return json.loads(line)
    except ValueError:
        raise SweepError(f"{path}: line {n} is damaged (not JSON)") from None


def _check_header(path: str, there: dict[str, object], here: dict[str, object]) -> None:
    for key in sorted(set(there) | set(here)):
        a, b = there.get(key), here.get(key)
        if a != b and not (_both_nan(a, b)):
            shown = f"{a!r} there, {b!r} here"
            if len(shown) > 80:
                shown = "different values"
            raise SweepError(
                f"{path} is from another sweep: {key} differs ({shown}); "
                "remove it or choose another --out"
            )


def _both_nan(a: object, b: object) -> bool:
    return isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)


# -- running a sweep --------------------------------------------------------------------------


def run_sweep(
    runner: Runner,
    cells: Sequence[Task],
    *,
    journal: Journal | None = None,
    done: dict[int, Row] | None = None,
    side: Sequence[Task] = (),
    on_done: Callable[[int], None] | None = None,
) -> tuple[list[Row], list[Any]]:
    """Run the cells not in `done` (plus `side` tasks, not journaled or counted, first).

    Each cell's row is journaled as it arrives; returns (rows in cell order, side results).
    `done` is updated in place. After an interrupt it may lack the last row journaled;
    :meth:`Journal.kept` counts what the file holds.
    """
    done = {} if done is None else done
    todo = [k for k in range(len(cells)) if k not in done]
    side_results: dict[int, Any] = {}
    for k, result in runner.unordered([*side, *(cells[i] for i in todo)]):
        if k < len(side):
            side_results[k] = result
            continue
        index = todo[k - len(side)]
        if journal is not None:
            journal.record(index, result)
        done[index] = result
        if on_done is not None:
            on_done(len(done))
    return [done[k] for k in range(len(cells))], [side_results[k] for k in range(len(side))]


class Progress:
    """Cells done / total, rate and ETA on stderr, at most once a second (and at the end).

    `start` cells were done before this run (a resume): the rate counts only the new ones.
    """

    def __init__(self, name: str, total: int, *, start: int = 0) -> None:
        self.name = name
        self.total = total
        self.start = start
        self.started = time.monotonic()
        self.shown = -math.inf
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int) -> None:
        now = time.monotonic()
        if done < self.total and now - self.shown < 1.0:
            return
        self.shown = now
        elapsed = now - self.started
        rate = (done - self.start) / elapsed if elapsed > 0.0 else 0.0
        eta = (self.total - done) / rate if rate > 0.0 else math.inf
        end = "\n" if done == self.total or not self.tty else ""
        sys.stderr.write(
            f"\r{self.name}: {done}/{self.total} cells  {rate:.2f} cells/s  ETA {eta:.0f} s  {end}"
        )
        sys.stderr.flush()
