"""The folder rule: only nodes/, ros/qos.py, ros/convert.py and the graph benchmark load
rclpy; every other module of the core, the lab, the bags and the ROS definitions imports
without it (so each can be used, and tested, where ROS is not)."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path

import huygens_ros

WITH_ROS = {"huygens_ros.ros.qos", "huygens_ros.ros.convert", "huygens_ros.studies.bench"}
ROS_PACKAGES = ("rclpy", "std_msgs", "rosgraph_msgs", "builtin_interfaces", "rcl_interfaces")


def pure_modules() -> list[str]:
    found = [m.name for m in pkgutil.walk_packages(huygens_ros.__path__, "huygens_ros.")]
    # _kernel is the C kernel's shared library, loaded with ctypes, not a Python module.
    return sorted(m for m in found if not m.startswith("huygens_ros.nodes")
                  and m not in WITH_ROS and not m.endswith("._kernel"))


def test_the_pure_rooms_import_no_ros(tmp_path: Path) -> None:
    modules = pure_modules()
    assert {"huygens_ros.sim.wall", "huygens_ros.lab.analysis", "huygens_ros.bag.writer",
            "huygens_ros.ros.topics", "huygens_ros.cli.rig"} <= set(modules)
    code = (f"import importlib, sys; [importlib.import_module(m) for m in {modules!r}]; "
            f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {ROS_PACKAGES!r}); "
            "print(bad); sys.exit(1 if bad else 0)")
    # From elsewhere than the source tree: the installed package, as the walk saw it.
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
