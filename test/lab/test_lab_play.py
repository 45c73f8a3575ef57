"""`huygens-rig play --analyze` on an imported (measured) bag: real processes over loopback.

Expected to fail until the analyzer can take a measured bag: it releases crossings only
when the photogate's status says they have all arrived, ends only when every clock's
lockstep status says DONE, and acks (which pace the player) only as motion or gate progress
comes in.  A measured bag has none of these and must not fake them; so today the analysis
gets no crossing, and the analyzer exits 1 once the player is gone (a bag longer than the
player's 500 s lead hangs instead, the player waiting for an ack that never comes).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from lab_helpers import ROOT, twin_stamps

from huygens_ros.lab import crossings_import, synthetic

RIG = str(Path(sys.executable).parent / "huygens-rig")


@pytest.mark.xfail(strict=True, reason="the analyzer needs clock and gate statuses that a "
                                       "measured bag cannot have (see the module's docstring)")
def test_play_analyze_on_an_imported_bag_gives_the_imported_analysis(tmp_path: Path) -> None:
    # 300 periods: shorter than the player's lead, so a failure ends instead of hanging
    short = {k: [s / 1e9 for s in v[:300]] for k, v in twin_stamps().items()}
    log = tmp_path / "short.csv"
    log.write_text(synthetic.csv_text(short))
    _, imported = crossings_import.import_files([log], tmp_path / "bag")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    r = subprocess.run([RIG, "play", str(tmp_path / "bag"), "--analyze", "--summary",
                        str(tmp_path / "played.json")], capture_output=True, text=True,
                       env=env, timeout=120, cwd=ROOT, stdin=subprocess.DEVNULL)
    played = json.loads((tmp_path / "played.json").read_text())
    assert played["clocks"] == imported["clocks"]
    assert played["pairs"] == imported["pairs"]
    assert r.returncode == 0, r.stderr[-2000:]
