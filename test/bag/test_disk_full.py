"""A full disk, for real (a small tmpfs): one-line BagErrors, and what was written survives."""

from __future__ import annotations

import os
import random
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from huygens_ros.bag import BagWriter, open_bag
from huygens_ros.bag.repair import repair
from huygens_ros.errors import BagError

SEC = 1_000_000_000
STEP_NS = 100_000_000  # ten messages per 1 s chunk


def _mount(directory: Path, size: str) -> None:
    subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(directory)],
        check=True,
        capture_output=True,
        text=True,
        timeout=30,
    )


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 512 KiB tmpfs, unmounted afterwards; skipped where mounting is not permitted."""
    directory = tmp_path / "disk"
    directory.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command here: cannot make a small filesystem")
    try:
        _mount(directory, "512k")
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"cannot mount a tmpfs here ({exc.stderr.strip()}); needs root")
    try:
        yield directory
    finally:
        subprocess.run(["umount", "-l", str(directory)], check=False, timeout=30)


def _grow(directory: Path, size: str) -> None:
    subprocess.run(
        ["mount", "-o", f"remount,size={size}", str(directory)],
        check=True,
        capture_output=True,
        timeout=30,
    )


def _payload(i: int) -> bytes:
    # Incompressible, so that chunks take real space; a CDR string-ish body.
    noise = random.Random(i).randbytes(3000)
    return b"\x00\x01\x00\x00" + len(noise).to_bytes(4, "little") + noise


def _fill(directory: Path) -> Path:
    """Take every free byte of the filesystem; returns the filler file."""
    filler = directory / "filler"
    with open(filler, "wb", buffering=0) as out:
        try:
            while True:
                out.write(bytes(4096))
        except OSError:
            pass
    return filler


def test_disk_full_while_recording_is_one_bag_error(small_disk: Path) -> None:
    path = small_disk / "run"
    written, safe = [], 0
    w = BagWriter(path, metadata={"seed": 4}, flush_every_ns=SEC)
    w.add_topic("/analyzer/summary", "std_msgs/msg/String")
    with pytest.raises(BagError) as info:
        for i in range(10_000):
            chunks = w.chunk_count
            w.write("/analyzer/summary", i * STEP_NS, _payload(i))
            if w.chunk_count > chunks:
                safe = i  # every message before this one is in a closed chunk
            written.append(i)
    text = str(info.value)
    assert "\n" not in text and str(path) in text and "No space left on device" in text
    assert "huygens-rig repair" in text
    assert safe > 30  # the disk filled up mid-run, not at the start
    with pytest.raises(BagError, match="No space left"):
        w.write("/analyzer/summary", 10**15, b"")  # the writer stays failed
    w.close()  # the error was raised once; closing only lets go of the files

    _grow(small_disk, "8m")  # room for the repaired copy
    report = repair(path)
    got = [raw for _, _, _, raw in open_bag(path).messages()]
    assert safe <= len(got) <= len(written)
    assert got == [_payload(i) for i in range(len(got))]  # exactly what was written
    assert report["messages"] == len(got) and open_bag(path).metadata["seed"] == 4


def test_disk_full_at_close_keeps_every_chunk(small_disk: Path) -> None:
    path = small_disk / "run"
    w = BagWriter(path, metadata={}, flush_every_ns=SEC)
    w.add_topic("/analyzer/summary", "std_msgs/msg/String")
    for i in range(60):
        w.write("/analyzer/summary", i * STEP_NS, _payload(i))
    w.flush()
    filler = _fill(small_disk)
    with pytest.raises(BagError, match=r"cannot finish the bag: No space left on device"):
        w.close()
    filler.unlink()
    repair(path)
    got = [raw for _, _, _, raw in open_bag(path).messages()]
    assert got == [_payload(i) for i in range(60)]


def test_repair_on_a_full_disk_changes_nothing(small_disk: Path) -> None:
    path = small_disk / "run"
    w = BagWriter(path, metadata={}, flush_every_ns=SEC)
    w.add_topic("/analyzer/summary", "std_msgs/msg/String")
    for i in range(40):
        w.write("/analyzer/summary", i * STEP_NS, _payload(i))
    w.close()
    mcap = path / "run_0.mcap"
    os.truncate(mcap, mcap.stat().st_size - 6000)
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    filler = _fill(small_disk)
    with pytest.raises(BagError, match="repair failed, nothing changed: No space left"):
        repair(path)
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before
    filler.unlink()
    assert repair(path)["messages"] == 30  # the last (cut) chunk's ten are gone


def test_a_recording_run_on_a_full_disk_ends_in_one_clear_line(small_disk: Path) -> None:
    """The real analyzer, recording a run that outgrows the disk: no traceback."""
    rig = Path(sys.executable).parent / "huygens-rig"
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    path = small_disk / "run"
    run = subprocess.run(
        [str(rig), "run", "--periods", "20000", "--record", str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=240,
        stdin=subprocess.DEVNULL,
    )
    output = run.stdout + run.stderr
    assert run.returncode != 0
    assert "Traceback" not in output, output[-3000:]
    errors = [line for line in output.splitlines() if "No space left on device" in line]
    assert errors and all(str(path) in line for line in errors), output[-3000:]
    _grow(small_disk, "8m")
    report = repair(path)
    assert report["messages"] > 100 and open_bag(path).message_count == report["messages"]
