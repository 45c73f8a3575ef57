"""Output directories are written whole or not at all."""

from __future__ import annotations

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
