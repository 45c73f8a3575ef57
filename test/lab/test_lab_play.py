"""`huygens-rig play --analyze` on an imported (measured) bag: real processes over loopback.

A measured bag has crossings only: no clock or gate statuses, no motion.  In playback the
analyzer's progress is the latest time it has received and it ends when it has every
message the player announced, so such a bag replays into the imported analysis.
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


@pytest.mark.parametrize("periods", [300, 1000])
def test_play_analyze_on_an_imported_bag_gives_the_imported_analysis(tmp_path: Path,
                                                                     periods: int) -> None:
    # 1000 periods (1400 s) is well past the player's 500 s flow lead: the acks must flow.
    short = {k: [s / 1e9 for s in v[:periods]] for k, v in twin_stamps().items()}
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
