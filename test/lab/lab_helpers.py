"""Shared by the lab tests: the twin's own crossings, and running the import command."""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import pytest

from huygens_ros.lab import crossings_import
from huygens_ros.lab.synthetic import twin_crossings

ROOT = Path(__file__).resolve().parents[2]
BAGS = ROOT / "bags"
LOCKED_BAG = BAGS / "fig4_eps1.5e-4"  # 2000 periods, phase noise, 1 ms board jitter


@functools.cache
def twin_stamps(bag: Path = LOCKED_BAG) -> dict[int, tuple[int, ...]]:
    return {k: tuple(v) for k, v in twin_crossings(bag).items()}


def twin_times(bag: Path = LOCKED_BAG) -> dict[int, list[float]]:
    return {k: [s / 1e9 for s in v] for k, v in twin_stamps(bag).items()}


def run_import(*args: str | Path) -> tuple[int, str, str]:
    """`huygens-rig import ARGS` in a process of its own: (exit code, stdout, stderr)."""
    r = subprocess.run([sys.executable, "-m", "huygens_ros.lab.crossings_import",
                        *map(str, args)], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    return r.returncode, r.stdout, r.stderr


def import_in_process(
    capsys: pytest.CaptureFixture[str], *args: str | Path
) -> tuple[int, str, str]:
    code = crossings_import.main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err
