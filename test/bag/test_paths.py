"""Paths that are not bags, for every command that takes one: one line, no hang, no change."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from huygens_ros.bag import BagWriter, open_bag
from huygens_ros.bag.repair import repair
from huygens_ros.errors import BagError

RIG = Path(sys.executable).parent / "huygens-rig"
COMMANDS = ("play", "report", "repair")


def run_rig(*args: str, user: str | None = None) -> subprocess.CompletedProcess[str]:
    """`huygens-rig ARGS`, as another user if asked; a hang fails the test, not the suite."""
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    cmd = [str(RIG), *args]
    if user is not None:
        cmd = ["setpriv", f"--reuid={user}", f"--regid={user}", "--clear-groups", *cmd]
        env["HOME"] = "/tmp"
    return subprocess.run(
        cmd, capture_output=True, text=True, env=env, timeout=60, stdin=subprocess.DEVNULL
    )


def one_line(result: subprocess.CompletedProcess[str]) -> str:
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert result.returncode != 0, result
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]


def _bag(path: Path) -> Path:
    with BagWriter(path, metadata={"seed": 1}) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for i in range(50):
            w.write("/clock", i * 10**8, b"\x00\x01\x00\x00" + i.to_bytes(8, "little"))
    return path


def test_a_name_too_long(tmp_path: Path) -> None:
    path = tmp_path / ("x" * 300)
    for command in COMMANDS:
        assert "File name too long" in one_line(run_rig(command, str(path))), command


def test_a_path_through_a_file(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("x")
    path = tmp_path / "notes.txt" / "bag"
    for command in COMMANDS:
        assert "not a directory" in one_line(run_rig(command, str(path))), command


@pytest.fixture
def unreadable_bag() -> Iterator[Path]:
    """A bag in a directory only root may enter (in a world-readable temporary dir)."""
    if shutil.which("setpriv") is None or os.geteuid() != 0:
        pytest.skip("needs root and setpriv to try the bag as an unprivileged user")
    top = Path(tempfile.mkdtemp(prefix="huygens-eacces-"))
    try:
        top.chmod(0o755)
        bag = _bag(top / "bag")
        bag.chmod(0o700)
        yield bag
    finally:
        shutil.rmtree(top)


def test_a_directory_the_user_may_not_read(unreadable_bag: Path) -> None:
    for command in COMMANDS:
        line = one_line(run_rig(command, str(unreadable_bag), user="65534"))
        assert "Permission denied" in line and str(unreadable_bag) in line, command
    assert open_bag(unreadable_bag).message_count == 50  # root still reads it


def test_fifos_are_refused_unopened(tmp_path: Path) -> None:
    bare = tmp_path / "pipe.mcap"
    os.mkfifo(bare)
    inside = _bag(tmp_path / "bag")
    (inside / "bag_0.mcap").unlink()
    os.mkfifo(inside / "bag_0.mcap")
    meta = _bag(tmp_path / "meta")
    (meta / "metadata.yaml").unlink()
    os.mkfifo(meta / "metadata.yaml")
    for path in (bare, inside, meta):
        for command in COMMANDS:
            assert "not a regular file" in one_line(run_rig(command, str(path))), command


def test_metadata_yaml_that_is_a_directory_is_refused_before_anything_changes(
    tmp_path: Path,
) -> None:
    bag = _bag(tmp_path / "bag")
    mcap = bag / "bag_0.mcap"
    os.truncate(mcap, mcap.stat().st_size - 100)  # needs a repair
    (bag / "metadata.yaml").unlink()
    (bag / "metadata.yaml").mkdir()
    before = mcap.read_bytes()
    with pytest.raises(BagError, match="metadata.yaml is a directory"):
        repair(bag)
    assert mcap.read_bytes() == before
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml"]
    for command in COMMANDS:
        assert "metadata.yaml is a directory" in one_line(run_rig(command, str(bag))), command


def test_the_writer_names_a_bad_target_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("x")
    for path, words in (
        (tmp_path / ("x" * 300), "File name too long"),
        (tmp_path / "notes.txt" / "bag", "not a directory"),
    ):
        with pytest.raises(BagError, match=words) as info:
            BagWriter(path, metadata={})
        assert "\n" not in str(info.value) and str(path) in str(info.value)
