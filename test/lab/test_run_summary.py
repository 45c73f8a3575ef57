"""The run's summary: the node's verdicts added to the analysis, and written atomically."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from huygens_ros.lab.run_summary import run_summary, summary_paths, write_summary


def test_verdicts_and_deterministic_messages() -> None:
    s = run_summary({"pairs": {}}, complete=True, revived=False, untrusted=[],
                    run={"seed": 3}, counts={"/b": 2, "/a": 1, "/ack": 9},
                    deterministic={"/a", "/b"})
    assert s == {"pairs": {}, "complete": True, "exact": True, "reason": None,
                 "run": {"seed": 3}, "messages": {"/a": 1, "/b": 2}}
    assert list(s["messages"]) == ["/a", "/b"]


@pytest.mark.parametrize(("complete", "revived", "expect"), [
    (True, False, True), (False, False, False), (True, True, False)])
def test_complete_unless_interrupted_or_revived(complete: bool, revived: bool,
                                                expect: bool) -> None:
    s = run_summary({}, complete=complete, revived=revived, untrusted=[], run={}, counts={},
                    deterministic=())
    assert s["complete"] is expect


def test_reason_lists_why_not_exact_in_order() -> None:
    s = run_summary({}, complete=True, revived=False, untrusted=["clock_2 lost", "came back"],
                    run={}, counts={}, deterministic=())
    assert s["exact"] is False and s["reason"] == "clock_2 lost; came back"


def test_paths() -> None:
    assert summary_paths(summary_file="", record="") == []
    assert summary_paths(summary_file="s.json", record="bag") == [
        Path("s.json"), Path("bag") / "summary.json"]


def test_written_whole_replacing_the_old_and_leaving_no_temporary(tmp_path: Path) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text("old")
    text = json.dumps({"x": 1}, indent=2)
    write_summary(text, [a, b])
    assert json.loads(a.read_text()) == json.loads(b.read_text()) == {"x": 1}
    assert a.read_text().endswith("}\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.json"]


def test_a_failed_write_leaves_the_old_file(tmp_path: Path) -> None:
    a = tmp_path / "a.json"
    a.write_text("old")
    (tmp_path / "a.json.tmp").mkdir()  # the temporary cannot be written
    with pytest.raises(OSError):
        write_summary("new", [a])
    assert a.read_text() == "old"
