"""The launcher's command line: what it refuses, in one line, before it starts anything."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from huygens_ros.cli import rig
from huygens_ros.errors import ParameterError
from huygens_ros.sim.params import ClockParams


def one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_record_into_a_file_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert rig.main(["run", "--periods", "5", "--record", str(f)]) == 2
    assert f"--record {f}: exists and is not a directory" in one_line(capsys)


def test_summary_into_a_directory_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert rig.main(["run", "--periods", "5", "--summary", str(tmp_path)]) == 2
    assert f"--summary {tmp_path}: is a directory" in one_line(capsys)
    assert list(tmp_path.parent.glob(f"{tmp_path.name}.tmp")) == []


def test_summary_where_nothing_can_be_written_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = Path("/proc/huygens-summary.json")  # writable by nobody, root included
    assert rig.main(["run", "--periods", "5", "--summary", str(target)]) == 2
    assert f"--summary {target}: cannot write in /proc" in one_line(capsys)
    missing = tmp_path / "no" / "s.json"
    assert rig.main(["play", "bags/x", "--summary", str(missing)]) == 2
    assert f"--summary {missing}: {missing.parent} is not a directory" in one_line(capsys)


@pytest.mark.parametrize("value", ["nan", "inf", "-1"])
def test_start_offset_must_be_finite_and_not_negative(
    value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as e:
        rig.main(["play", "bags/x", "--start-offset", value])
    assert e.value.code == 2
    assert "--start-offset" in capsys.readouterr().err


def test_an_over_long_path_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    path = "/" + "a" * 300
    assert rig.main(["play", path]) == 1
    line = one_line(capsys)
    assert "File name too long" in line and "aaaa" in line


def test_an_unreadable_bag_directory_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if os.geteuid() == 0:
        pytest.skip("root reads every directory")
    d = tmp_path / "bag"
    d.mkdir(mode=0)
    try:
        assert rig.main(["play", str(d)]) == 1
        assert str(d) in one_line(capsys)
    finally:
        d.chmod(0o755)


def test_bench_core_checks_its_periods(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        rig.main(["bench", "core", "--periods", "-5"])
    assert e.value.code == 2
    assert "--periods: must be >= 1: '-5'" in capsys.readouterr().err


def test_predictions_leave_out_what_theory_cannot_say() -> None:
    """mu = 1e10 made the formulas divide by zero; such a clock is refused before theory
    is asked, and an uncoupled pair has no locked state to predict."""
    with pytest.raises(ParameterError, match="mu"):
        ClockParams(mu=1e10, omega=4.49)
    c1, c2 = ClockParams(omega=4.49), ClockParams(omega=4.48)
    assert "locked_delay_exact" not in rig.predictions(c1, c2, {"alpha": 0.0})
    paper = rig.predictions(ClockParams(omega=4.48814), ClockParams(omega=4.48784), {})
    assert set(paper) == {"locked_delay_paper", "locked_delay_exact"}


def test_periods_must_keep_simulated_time_in_int64_ns() -> None:
    period = ClockParams().period
    limit = int((2**63 - 1) / (period * 1e9)) - 1
    rig._check_periods(limit, period)
    with pytest.raises(rig.UsageError, match=f"--periods {limit + 1}: at most {limit}"):
        rig._check_periods(limit + 1, period)
