"""The scene through the graph: `run --scene --record` draws every frame of the run, the
same frames again for the same seed (bags/scene_fig4 remade), and leaves the run itself
as it is without a scene."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

from conftest import BIN, env

from huygens_ros.bag.reader import open_bag
from huygens_ros.ros import topics
from huygens_ros.view import scene

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "bags" / "scene_fig4"


def rig(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "huygens-rig"), *args], capture_output=True, text=True,
                          env=env(), timeout=timeout, cwd=ROOT)


def decoded(path: Path, names: list[str]) -> dict[str, list[tuple[int, Any]]]:
    """Values, not bytes (rclpy leaves CDR padding unwritten), topic by topic."""
    bag = open_bag(path)
    return {t: [(ts, bag.deserialize(tp, raw)) for _, tp, ts, raw in bag.messages([t])]
            for t in names}


def test_the_scene_bag_is_remade_exactly_and_the_run_is_the_same_without_it(
        tmp_path: Path) -> None:
    args = json.loads((SHIPPED / "made_with.json").read_text())["args"]
    assert "--scene" in args
    again = rig(*args, "--record", str(tmp_path / "again"))
    assert again.returncode == 0, again.stderr[-2000:]
    plain = rig(*[a for a in args if a != "--scene"], "--record", str(tmp_path / "plain"))
    assert plain.returncode == 0, plain.stderr[-2000:]

    shipped = decoded(SHIPPED, [topics.SCENE])[topics.SCENE]
    remade = decoded(tmp_path / "again", [topics.SCENE])[topics.SCENE]
    # Every frame from 0 to the run's end, one per 1/fps of simulated time, and the same.
    fps = open_bag(SHIPPED).metadata["scene"]["fps"]
    step = scene.step_ns(fps)
    end = open_bag(SHIPPED).end_ns
    assert end is not None
    assert [t for t, _ in shipped] == [k * step for k in range(end // step + 1)]
    assert remade == shipped

    keep = sorted(topics.deterministic_topics(["clock_1", "clock_2"]))
    with_scene, without = decoded(tmp_path / "again", keep), decoded(tmp_path / "plain", keep)
    assert sum(map(len, without.values())) > 1000 and with_scene == without
