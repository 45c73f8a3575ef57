import xml.etree.ElementTree as ET
from glob import glob
from pathlib import Path

from setuptools import Extension, find_packages, setup

PACKAGE = "huygens_ros"
EXECUTABLES = ["clock", "clock_host", "photogate", "analyzer", "player", "scene", "live"]


def manifest_version() -> str:
    """The version package.xml gives: its one source (colcon and rosdep read that file)."""
    version = ET.parse(Path(__file__).resolve().parent / "package.xml").findtext("version")
    if not version:
        raise SystemExit("package.xml: no <version>")
    return version.strip()


setup(
    name=PACKAGE,
    version=manifest_version(),
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={f"{PACKAGE}.ros": ["*.xml"]},  # the Fast DDS profile (ros/env.py)
    # The exact event loop in C for whole runs and maps; loaded with ctypes, no Python API.
    ext_modules=[
        Extension(
            f"{PACKAGE}.sim._kernel",
            sources=[f"{PACKAGE}/sim/_kernel.c"],
            extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math"],
            py_limited_api=True,
        )
    ],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        # Where `ros2 run huygens_ros <exe>` looks (pip puts console scripts in bin/).
        (f"lib/{PACKAGE}", [f"scripts/{exe}" for exe in EXECUTABLES]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="huygens_ros developers",
    maintainer_email="huygens_ros@example.org",
    description="Digital twin of Huygens' sympathy of clocks on ROS 2",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "huygens-rig = huygens_ros.cli.main:main",
        ],
    },
)
