"""Output directories are written whole or not at all."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from huygens_ros.errors import HuygensError
from huygens_ros.lab import staging


class Refused(HuygensError):
    pass


def test_a_completed_block_is_renamed_into_place(tmp_path: Path) -> None:
    out = tmp_path / "a" / "out"
    with staging.staged(out, error=Refused, suffix=".writing") as d:
        assert d.name == "out" and not out.exists()
        (d / "x.txt").write_text("x")
    assert (out / "x.txt").read_text() == "x"
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]


def test_a_failed_block_leaves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with pytest.raises(RuntimeError), staging.staged(out, error=Refused, suffix=".w") as d:
        (d / "half.txt").write_text("half")
        raise RuntimeError("disk full")
    assert list(tmp_path.iterdir()) == []


def test_an_empty_directory_is_taken_and_a_full_one_refused(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    with staging.staged(empty, error=Refused, suffix=".w") as d:
        (d / "y").write_text("y")
    assert (empty / "y").exists()
    with pytest.raises(Refused, match="not empty"), staging.staged(empty, error=Refused,
                                                                   suffix=".w"):
        pass
    (tmp_path / "file").write_text("")
    with pytest.raises(Refused, match="not a directory"):
        staging.check_out(tmp_path / "file", Refused)


def _write(out: Path) -> str:
    with staging.staged(out, error=Refused, suffix=".w") as d:
        (d / "x").write_text("x")
    return "done"


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGINT], ids=["kill", "ctrl-c"])
def test_an_interrupt_as_the_output_goes_into_place_is_told_it_is_there(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        stop: signal.Signals) -> None:
    # A signal lands between two bytecodes; here, the one right after the rename.
    rename = os.rename

    def rename_then_stop(src: str | Path, dst: str | Path) -> None:
        rename(src, dst)
        os.kill(os.getpid(), stop)

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    monkeypatch.setattr(os, "rename", rename_then_stop)
    out = tmp_path / "out"
    try:
        code, got = staging.run_command("prog", lambda: _write(out), interrupted="none")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert (code, got) == (130, None)
    assert (out / "x").read_text() == "x"
    assert capsys.readouterr().err == f"prog: interrupted; {out} written whole\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_an_interrupt_before_the_output_is_in_place_leaves_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def work() -> None:
        with staging.staged(tmp_path / "out", error=Refused, suffix=".w") as d:
            (d / "x").write_text("x")
            os.kill(os.getpid(), signal.SIGTERM)

    assert staging.run_command("prog", work, interrupted="nothing written") == (130, None)
    assert capsys.readouterr().err == "prog: interrupted; nothing written\n"
    assert list(tmp_path.iterdir()) == []
