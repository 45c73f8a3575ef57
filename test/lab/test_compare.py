"""huygens-rig compare: a recording and a twin side by side, from their crossings alone."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lab_helpers import BAGS, LOCKED_BAG, ROOT, twin_times

from huygens_ros.bag.writer import BagWriter
from huygens_ros.lab import compare, compare_figures, crossings_import
from huygens_ros.lab.compare_data import ROWS
from huygens_ros.lab.synthetic import csv_text
from huygens_ros.ros import cdr, topics
from huygens_ros.sim.fast import simulate
from huygens_ros.sim.params import PAPER_OMEGA, PAPER_T0, ClockParams, WallParams

SLIPPING_BAG = BAGS / "fig4_eps3e-3"
GATE_OFFSET = 0.25 * 2.0 * math.pi / PAPER_OMEGA


def by_key(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["key"]: r for r in rows}


def log_of(times: dict[int, list[float]], path: Path) -> Path:
    # Nanoseconds: the log holds the bag's stamps exactly.
    path.write_text(csv_text(times, header=["the twin's crossings"], digits=9))
    return path


def test_a_twin_run_and_the_log_of_its_crossings_agree_on_every_row(tmp_path: Path) -> None:
    log = log_of(twin_times(LOCKED_BAG), tmp_path / "log.csv")
    rows = compare.compare(log, LOCKED_BAG, tmp_path / "out")
    assert [r["key"] for r in rows] == [r.key for r in ROWS]
    for r in rows:
        assert r["data"] == r["twin"], r
        assert r["twin_minus_data"] in (0, 0.0, None), r
    # Not vacuous: the run's rows hold numbers, and the run locked.
    got = by_key(rows)
    assert got["periods"]["data"] > 1900 and got["plateaus"]["data"] >= 1
    assert 0.0 < got["locked_fraction"]["data"] <= 1.0
    assert got["correlation"]["data"] is not None
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["compare.md", "compare.json", *compare_figures.FIGURES])
    report = json.loads((out / "compare.json").read_text())
    assert report["rows"] == json.loads(json.dumps(rows))
    assert report["sides"]["data"]["kind"] == "log" and report["sides"]["twin"]["kind"] == "bag"
    md = (out / "compare.md").read_text()
    assert md.count("\n| ") == len(ROWS) + 1  # header and one line per row


def test_an_imported_bag_is_the_same_recording(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    log = log_of(twin_times(LOCKED_BAG), tmp_path / "log.csv")
    assert crossings_import.main([str(log), "--out", str(tmp_path / "lab")]) == 0
    rows = compare.compare(tmp_path / "lab", LOCKED_BAG, tmp_path / "out")
    assert all(r["data"] == r["twin"] for r in rows)


def test_two_different_runs_differ_where_they_should(tmp_path: Path) -> None:
    got = by_key(compare.compare(LOCKED_BAG, SLIPPING_BAG, tmp_path / "out"))
    # The same rig: two clocks, 2000 periods of ~1.4 s.
    assert got["clocks"]["data"] == got["clocks"]["twin"] == 2
    assert got["mean_period"]["data"] == pytest.approx(got["mean_period"]["twin"], rel=1e-3)
    # eps 20 times larger: it slips (drifts and gains more), the locked one sits still.
    assert got["last_delay"]["twin"] - got["first_delay"]["twin"] > 1.0
    assert abs(got["last_delay"]["data"] - got["first_delay"]["data"]) < 0.5
    assert got["drift"]["twin"] > 5 * abs(got["drift"]["data"])
    assert got["drift"]["twin_minus_data"] > 0


def _pair_log(path: Path, *, common: float, periods: int = 20000, seed: int = 2) -> Path:
    clocks = [ClockParams(omega=PAPER_OMEGA + 1.5e-4, noise=0.093, noise_common=common),
              ClockParams(omega=PAPER_OMEGA - 1.5e-4, initial_phase=PAPER_T0, noise=0.093,
                          noise_common=common)]
    run = simulate(clocks, WallParams.uniform(2, 7e-4), periods=periods, seed=seed)
    rng = np.random.default_rng(seed)
    times = {k + 1: sorted((ks + GATE_OFFSET + 1e-3 * rng.standard_normal(len(ks))).tolist())
             for k, ks in enumerate(run.kicks)}
    return log_of(times, path)


def test_the_wall_noise_shows_in_the_correlation_row_only(tmp_path: Path) -> None:
    # The rig's periods move together (r > 0.97); a twin without common noise cannot.
    data = _pair_log(tmp_path / "rig.csv", common=0.3)
    twin = _pair_log(tmp_path / "twin.csv", common=0.0)
    got = by_key(compare.compare(data, twin, tmp_path / "out"))
    assert got["correlation"]["data"] > 0.9 > 0.6 > got["correlation"]["twin"]
    assert got["coupled_std"]["data"] > 2 * got["coupled_std"]["twin"]
    # The lock itself is alike: same level, both locked most of the time.
    assert got["plateau_level"]["twin_minus_data"] == pytest.approx(0.0, abs=0.05)
    assert got["locked_fraction"]["data"] > 0.5 and got["locked_fraction"]["twin"] > 0.5


# -- bad inputs ------------------------------------------------------------------------------
def _missing(d: Path) -> Path:
    return d / "nothing-here"


def _empty_dir(d: Path) -> Path:
    (d / "empty-dir").mkdir()
    return d / "empty-dir"


def _no_crossings(d: Path) -> Path:
    with BagWriter(d / "nocross", metadata={"made_by": "test"}) as bag:
        bag.add_topic(topics.LOCKED, topics.BOOL, qos=topics.qos_record(topics.LOCKED, 1.0))
        bag.write(topics.LOCKED, 1, cdr.pack_bool(True))
    return d / "nocross"


def _one_clock(d: Path) -> Path:
    (d / "one.csv").write_text("time,clock\n" + "".join(f"{1.4 * k:.6f},1\n" for k in range(40)))
    return d / "one.csv"


def _bad_header(d: Path) -> Path:
    (d / "bad.csv").write_text("when,who\n1,2\n")
    return d / "bad.csv"


@pytest.mark.parametrize(("make", "says"), [
    (_missing, "no such file"), (_empty_dir, "empty-dir"),
    (_no_crossings, "has no /photogate/crossings"), (_one_clock, "two clocks"),
    (_bad_header, "bad.csv"),
])
def test_a_bad_input_is_one_line_and_leaves_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], make: Any, says: str) -> None:
    bad = make(tmp_path)
    out = tmp_path / "out"
    for args in ([bad, LOCKED_BAG], [LOCKED_BAG, bad]):
        assert compare.main([*map(str, args), "--out", str(out)]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and says in err and err.startswith("huygens-rig compare:")
        assert not out.exists()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]


def test_an_output_directory_in_use_is_refused_untouched(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert compare.main([str(LOCKED_BAG), str(LOCKED_BAG), "--out", str(out)]) == 1
    assert "not empty" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_bad_arguments_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert compare.main([str(LOCKED_BAG)]) == 2
    assert compare.main([str(LOCKED_BAG), str(LOCKED_BAG), "--out", str(tmp_path / "o"),
                         "--window", "0"]) == 2
    assert not (tmp_path / "o").exists()


def test_the_launcher_runs_it(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "huygens_ros.cli.rig", "compare",
                        str(LOCKED_BAG), str(SLIPPING_BAG), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "| time locked | fraction |" in r.stdout
    r = subprocess.run([sys.executable, "-m", "huygens_ros.cli.rig", "compare",
                        str(tmp_path / "missing"), str(LOCKED_BAG), "--out", str(tmp_path / "p")],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "missing" in r.stderr
