"""Lock-map sweeps on the pool and on a real Dask LocalCluster (loopback, no dashboard):
same bytes either way, a lost worker costs only its tasks, an interrupted sweep resumes."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from distributed import Client, LocalCluster

from huygens_ros.studies import lockmap, sweep

# 36 cells of a few tens of milliseconds each: long enough to be caught mid-sweep.
GRID = ["--alpha", "2e-4", "1.2e-3", "6", "--eps", "0", "3e-3", "6", "--periods", "40000"]
CELLS = 36
RIG = str(Path(sys.executable).with_name("huygens-rig"))


def wait_for(cond: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def journal_cells(out: Path) -> int:
    path = out / lockmap.JOURNAL
    if not path.exists():
        return 0
    return max(0, path.read_bytes().count(b"\n") - 1)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The grid's CSV from the process pool, uninterrupted."""
    out = tmp_path_factory.mktemp("reference")
    assert lockmap.main([*GRID, "--workers", "2", "--out", str(out)]) == 0
    assert not (out / lockmap.JOURNAL).exists()  # a finished sweep leaves no journal
    return (out / "lockmap.csv").read_bytes()


@pytest.fixture
def cluster() -> Iterator[LocalCluster]:
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",  # type: ignore[no-untyped-call]
                      dashboard_address=None, silence_logs=logging.ERROR) as c:
        yield c


def test_local_cluster_writes_the_pools_bytes(reference: bytes, tmp_path: Path) -> None:
    assert lockmap.main([*GRID, "--scheduler", "local", "--workers", "2",
                         "--out", str(tmp_path)]) == 0
    assert (tmp_path / "lockmap.csv").read_bytes() == reference
    assert (tmp_path / "lockmap.png").stat().st_size > 1000


def test_resume_from_a_journal_filled_out_of_order(reference: bytes, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    # Every other cell, finished last-first as a cluster might: the CSV is still in grid order.
    argv = [*GRID, "--out", str(tmp_path)]
    tasks, header = _tasks_and_header(argv)
    journal, done = sweep.Journal.open(str(tmp_path / lockmap.JOURNAL), header, cells=CELLS)
    assert done == {}
    for k in reversed(range(0, CELLS, 2)):
        fn, args = tasks[k]
        journal.record(k, fn(*args))
    journal.close()
    assert lockmap.main([*argv, "--workers", "2"]) == 0
    assert f"resuming: {CELLS // 2} of {CELLS} cells" in capsys.readouterr().err
    assert (tmp_path / "lockmap.csv").read_bytes() == reference


def _tasks_and_header(argv: list[str]) -> tuple[list[sweep.Task], dict[str, object]]:
    args = lockmap._parser().parse_args(argv)
    alphas = lockmap._grid(lockmap._parser(), "alpha", args.alpha, (0.0, 0.0, 1))
    epss = lockmap._grid(lockmap._parser(), "eps", args.eps, (0.0, 0.0, 1))
    tasks: list[sweep.Task] = [
        (lockmap.cell, (float(a), float(e), args.periods, 0.0, 0)) for e in epss for a in alphas
    ]
    return tasks, lockmap._sweep_header(args, alphas, epss, len(tasks))


def _small_journal(out: Path, periods: str) -> Path:
    argv = ["--alpha", "7e-4", "7e-4", "1", "--eps", "1e-3", "2e-3", "2",
            "--periods", periods, "--out", str(out)]
    tasks, header = _tasks_and_header(argv)
    journal, _ = sweep.Journal.open(str(out / lockmap.JOURNAL), header, cells=len(tasks))
    journal.record(0, tasks[0][0](*tasks[0][1]))
    journal.close()
    return out / lockmap.JOURNAL


def test_a_journal_of_another_sweep_is_refused(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    path = _small_journal(tmp_path, "300")
    before = path.read_bytes()
    code = lockmap.main(["--alpha", "7e-4", "7e-4", "1", "--eps", "1e-3", "2e-3", "2",
                         "--periods", "400", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "another sweep: periods differs (300 there, 400 here)" in err
    assert path.read_bytes() == before and not (tmp_path / "lockmap.csv").exists()


def test_a_damaged_journal_is_refused_but_a_torn_last_line_recomputed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--alpha", "7e-4", "7e-4", "1", "--eps", "1e-3", "2e-3", "2",
            "--periods", "300", "--workers", "1", "--out", str(tmp_path)]
    path = _small_journal(tmp_path, "300")
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0] + "{oops\n" + lines[1])
    assert lockmap.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "line 2 is damaged" in err

    # A kill mid-write leaves the last line without its newline: that cell runs again.
    path.write_text(lines[0] + lines[1] + lines[1][: len(lines[1]) // 2])
    assert lockmap.main(argv) == 0
    assert "resuming: 1 of 2 cells" in capsys.readouterr().err
    rows = (tmp_path / "lockmap.csv").read_text().splitlines()
    assert len(rows) == 3


def test_an_unreachable_scheduler_is_one_line_within_the_timeout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    started = time.monotonic()
    code = lockmap.main(["--alpha", "7e-4", "7e-4", "1", "--eps", "1e-3", "1e-3", "1",
                         "--periods", "300", "--scheduler", address, "--connect-timeout", "2",
                         "--out", str(tmp_path)])
    took = time.monotonic() - started
    err = capsys.readouterr().err
    assert code == 2 and took < 30.0
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"--scheduler {address}: no scheduler reachable within 2 s" in err
    assert os.listdir(tmp_path) == []  # no journal of a sweep that never started


def test_a_scheduler_without_workers_is_one_line_within_the_timeout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with LocalCluster(n_workers=0, processes=True, host="127.0.0.1",  # type: ignore[no-untyped-call]
                      dashboard_address=None, silence_logs=logging.ERROR) as empty:
        code = lockmap.main(["--alpha", "7e-4", "7e-4", "1", "--eps", "1e-3", "1e-3", "1",
                             "--periods", "300", "--scheduler", empty.scheduler_address,
                             "--connect-timeout", "1", "--out", str(tmp_path)])
        with Client(empty) as theirs:  # type: ignore[no-untyped-call]
            # Still the user's, and still running: giving up closed only our client.
            assert theirs.scheduler_info()["address"] == empty.scheduler_address
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert f"--scheduler {empty.scheduler_address}: no worker joined within 1 s" in err


def test_workers_with_a_users_scheduler_is_a_usage_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as exc:
        lockmap.main(["--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"])
    assert exc.value.code == 2
    assert "--workers" in capsys.readouterr().err


def test_a_worker_killed_mid_sweep_costs_only_its_tasks(
    reference: bytes, cluster: LocalCluster, tmp_path: Path
) -> None:
    with Client(cluster) as client:  # type: ignore[no-untyped-call]
        pids = set(client.run(os.getpid).values())
        assert len(pids) == 2
        codes: list[int] = []
        sweep_thread = threading.Thread(target=lambda: codes.append(lockmap.main(
            [*GRID, "--scheduler", cluster.scheduler_address, "--out", str(tmp_path)])))
        sweep_thread.start()
        try:
            wait_for(lambda: journal_cells(tmp_path) >= 2, 120.0, "two cells journaled")
            victim = min(pids)
            os.kill(victim, signal.SIGKILL)
            left = CELLS - journal_cells(tmp_path)
        finally:
            sweep_thread.join(timeout=300.0)
        assert not sweep_thread.is_alive() and codes == [0]
        assert left > 0, "the sweep had ended before the worker was killed"
        wait_for(lambda: len(client.run(os.getpid)) == 2, 60.0, "the nanny's new worker")
        assert victim not in set(client.run(os.getpid).values())
    assert (tmp_path / "lockmap.csv").read_bytes() == reference


def _session_pids(sid: int) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2 :].split()
            if int(fields[3]) == sid and fields[0] != "Z":
                pids.append(int(entry))
    return pids


def _default_ctrl_c() -> None:
    # A test run started in the background of a shell inherits SIGINT ignored; the sweep
    # would rightly keep ignoring it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# Ctrl-C in a terminal reaches the whole process group (the workers too); a kill -9 only
# the sweep's process, whose workers must not outlive it.
INTERRUPTS = [
    pytest.param([], signal.SIGINT, True, id="pool-ctrl-c"),
    pytest.param([], signal.SIGKILL, False, id="pool-sigkill"),
    pytest.param(["--scheduler", "local"], signal.SIGINT, True, id="localcluster-ctrl-c"),
]


@pytest.mark.parametrize(("where", "stop", "to_group"), INTERRUPTS)
def test_an_interrupted_sweep_resumes(reference: bytes, tmp_path: Path, where: list[str],
                                      stop: signal.Signals, to_group: bool) -> None:
    cmd = [RIG, "lockmap", *GRID, *where, "--workers", "2", "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_default_ctrl_c)
    try:
        wait_for(lambda: journal_cells(tmp_path) >= 3 or proc.poll() is not None, 120.0,
                 "three cells journaled")
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        if to_group:
            os.killpg(proc.pid, stop)
        else:
            proc.send_signal(stop)
        _, err = proc.communicate(timeout=60.0)
        wait_for(lambda: not _session_pids(proc.pid), 20.0, "the workers to end")
    finally:
        if proc.poll() is None or _session_pids(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    kept = journal_cells(tmp_path)
    if stop == signal.SIGINT:
        assert proc.returncode == 130, err
        assert "Traceback" not in err, err
        assert f"interrupted: {kept} of {CELLS} cells kept" in err, err
    else:
        assert proc.returncode == -signal.SIGKILL, err
    assert 3 <= kept < CELLS
    assert not (tmp_path / "lockmap.csv").exists()

    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300.0)
    assert again.returncode == 0, again.stderr
    assert f"resuming: {kept} of {CELLS} cells" in again.stderr
    assert (tmp_path / "lockmap.csv").read_bytes() == reference
    assert not (tmp_path / lockmap.JOURNAL).exists()


def test_an_interrupt_just_after_a_row_is_written_counts_that_row(
        reference: bytes, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # Ctrl-C lands between two bytecodes; here, right after the third row reaches the file.
    record = sweep.Journal.record
    written: list[int] = []

    def record_then_ctrl_c(journal: sweep.Journal, index: int, row: sweep.Row) -> None:
        record(journal, index, row)
        written.append(index)
        if len(written) == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(sweep.Journal, "record", record_then_ctrl_c)
    assert lockmap.main([*GRID, "--workers", "2", "--out", str(tmp_path)]) == 130
    assert journal_cells(tmp_path) == 3
    assert f"interrupted: 3 of {CELLS} cells kept" in capsys.readouterr().err
    monkeypatch.undo()
    assert lockmap.main([*GRID, "--workers", "2", "--out", str(tmp_path)]) == 0
    assert f"resuming: 3 of {CELLS} cells" in capsys.readouterr().err
    assert (tmp_path / "lockmap.csv").read_bytes() == reference


def test_bench_runs_pool_and_cluster_and_compares(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert lockmap.main(["--alpha", "2e-4", "1.2e-3", "3", "--eps", "0", "3e-3", "3",
                         "--periods", "2000", "--workers", "2", "--bench",
                         "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "process pool (2 processes): " in out and "LocalCluster (2 workers): " in out
    assert "CSVs identical" in out and "LocalCluster / pool, best of 1: " in out
    assert (tmp_path / "lockmap.csv").exists() and not (tmp_path / lockmap.JOURNAL).exists()


def test_journal_rows_survive_json_exactly(tmp_path: Path) -> None:
    row = lockmap.cell(7e-4, 1.5e-3, 2000, 0.01, 3)
    journal, _ = sweep.Journal.open(str(tmp_path / "j.jsonl"), {"x": 1}, cells=1)
    journal.record(0, row)
    journal.close()
    _, done = sweep.Journal.open(str(tmp_path / "j.jsonl"), {"x": 1}, cells=1)
    assert lockmap._csv_text([done[0]]) == lockmap._csv_text([row])
    lines = (tmp_path / "j.jsonl").read_text().splitlines()
    assert json.loads(lines[0]) == {"journal": {"x": 1}}
