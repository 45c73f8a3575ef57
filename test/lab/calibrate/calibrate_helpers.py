"""Shared by the calibration tests: small twin-made data sets and the command."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from huygens_ros.lab.calibrate import cli, validate
from huygens_ros.lab.calibrate.data import Record, load
from huygens_ros.lab.calibrate.twin import Case

ROOT = Path(__file__).resolve().parents[3]
BAGS = ROOT / "bags"


def paper_case(eps: float, rho: float, *, gate: float = 1e-3) -> Case:
    return Case(eps=eps, alpha=7e-4, rho=rho, gate=gate, phase2=0.8 * math.pi)


def dirty(tmp_path: Path, case: Case, periods: int, seed: int) -> Record:
    """The twin's data set, damaged as a lab's, written as a log and read back."""
    log = tmp_path / f"log_{seed}.csv"
    validate.dirty_log(case, periods, seed, log)
    return load(log)


def run_cli(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err
