"""`ros2 run huygens_ros <exe>`: the ament index finds the package and its executables."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from ament_index_python.packages import PackageNotFoundError, get_package_prefix

from huygens_ros.cli import processes
from huygens_ros.errors import HuygensError

EXECUTABLES = ["clock", "clock_host", "photogate", "analyzer", "player", "scene", "live"]


@pytest.fixture
def index(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """This interpreter's prefix in the ament index, and no `ros2` command on PATH."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join([str(tmp_path), sys.prefix]))
    monkeypatch.setenv("PATH", str(tmp_path))
    return Path(get_package_prefix("huygens_ros"))


def test_the_package_is_in_the_ament_index(index: Path) -> None:
    assert index.resolve() == Path(sys.prefix).resolve()
    marker = index / "share" / "ament_index" / "resource_index" / "packages" / "huygens_ros"
    assert marker.is_file()


def test_the_package_manifest_is_installed(index: Path) -> None:
    manifest = index / "share" / "huygens_ros" / "package.xml"
    assert manifest.is_file()
    assert "<name>huygens_ros</name>" in manifest.read_text()


@pytest.mark.parametrize("exe", EXECUTABLES)
def test_each_executable_is_installed_and_runnable(index: Path, exe: str) -> None:
    path = index / "lib" / "huygens_ros" / exe
    assert path.is_file() and os.access(path, os.X_OK)
    text = path.read_text()
    assert text.startswith("#!") and f"huygens_ros.nodes.{exe} import main" in text


@pytest.mark.parametrize("exe", EXECUTABLES)
def test_executable_is_what_ros2_run_would_start(index: Path, exe: str) -> None:
    assert processes.executable(exe) == [str(index / "lib" / "huygens_ros" / exe)]


def test_a_missing_executable_is_an_error(index: Path) -> None:
    with pytest.raises(HuygensError, match="no executable 'bogus'"):
        processes.executable("bogus")


def test_a_package_outside_the_index_is_an_error(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(PackageNotFoundError):
        get_package_prefix("huygens_ros")
    with pytest.raises(HuygensError, match="ament index"):
        processes.executable("clock")


def test_with_ros2_on_path_the_real_ros2_run_is_used(index: Path, tmp_path: Path) -> None:
    ros2 = tmp_path / "ros2"
    ros2.write_text("#!/bin/sh\nexit 0\n")
    ros2.chmod(0o755)
    assert processes.executable("clock") == ["ros2", "run", "huygens_ros", "clock"]


def test_the_version_is_the_one_package_xml_gives(index: Path) -> None:
    """package.xml is the version's one source: the installed package reports it."""
    import xml.etree.ElementTree as ET

    import huygens_ros

    source = Path(__file__).resolve().parents[2] / "package.xml"
    installed = index / "share" / "huygens_ros" / "package.xml"
    versions = {ET.parse(p).findtext("version") for p in (source, installed)}
    assert versions == {huygens_ros.__version__}
