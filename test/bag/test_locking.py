"""A bag's writer holds a lock for the recording's life: repair refuses it, readers say so."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from huygens_ros.bag import BagWriter, open_bag
from huygens_ros.bag.repair import main as repair_main
from huygens_ros.bag.repair import repair
from huygens_ros.errors import BagError

REPO = Path(__file__).resolve().parents[2]

# Writes 2000 messages in 0.1 s chunks, says so, then waits for stdin: EOF closes the bag.
CHILD = textwrap.dedent(
    """
    import sys
    from huygens_ros.bag import BagWriter

    w = BagWriter(sys.argv[1], metadata={"seed": 1}, flush_every_ns=100_000_000)
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    for i in range(2000):
        w.write("/clock", i * 10_000_000, b"\\x00\\x01\\x00\\x00" + i.to_bytes(8, "little"))
    w.flush()
    print("ready", flush=True)
    sys.stdin.read()
    for i in range(2000, 2100):
        w.write("/clock", i * 10_000_000, b"\\x00\\x01\\x00\\x00" + i.to_bytes(8, "little"))
    w.close()
    print("closed", flush=True)
    """
)


def _recorder(path: Path) -> subprocess.Popen[str]:
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert child.stdout is not None
    ready, _, _ = select.select([child.stdout], [], [], 60)
    assert ready, "the recorder did not start in 60 s"
    line = child.stdout.readline()
    assert line == "ready\n", child.stderr.read() if child.stderr else line
    return child


def _files(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir()) if p.is_file()}


def test_repair_refuses_a_bag_whose_recorder_is_alive(tmp_path: Path) -> None:
    path = tmp_path / "live"
    child = _recorder(path)
    try:
        before = _files(path)
        with pytest.raises(BagError, match="still being recorded.*nothing changed"):
            repair(path)
        assert _files(path) == before
        # The readers (play, report) say why the bag cannot be opened yet.
        with pytest.raises(BagError, match="still being recorded"):
            open_bag(path)
        # The recorder carries on and finishes a whole bag: nothing was taken from it.
        assert child.stdin is not None
        child.stdin.close()
        assert child.wait(timeout=60) == 0, child.stderr.read() if child.stderr else ""
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=10)
    assert open_bag(path).message_count == 2100
    assert repair(path)["action"] == "nothing to repair"


def test_a_killed_recorders_bag_is_repairable_at_once(tmp_path: Path) -> None:
    from huygens_ros.bag.files import being_written

    path = tmp_path / "killed"
    child = _recorder(path)
    assert being_written(path / "killed_0.mcap")
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=10)
    assert not being_written(path / "killed_0.mcap")  # the kernel dropped the lock
    with pytest.raises(BagError, match=r"truncated; run `huygens-rig repair"):
        open_bag(path)
    report = repair(path)
    assert report["messages"] == 2000 and report["action"] == "repaired"
    assert open_bag(path).message_count == 2000


def test_the_lock_lives_exactly_as_long_as_the_writer(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from huygens_ros.bag.files import being_written

    w = BagWriter(tmp_path / "b", metadata={})
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    w.write("/clock", 5, b"\x00\x01\x00\x00" + bytes(8))
    w.flush()
    assert being_written(w.mcap_path)
    assert repair_main([str(tmp_path / "b")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "still being recorded" in err
    w.close()
    assert not being_written(w.mcap_path)
    assert repair_main([str(tmp_path / "b")]) == 0
    assert "nothing to repair" in capsys.readouterr().out
