"""huygens_ros: a ROS 2 digital twin of Huygens' sympathy of clocks."""

from importlib.metadata import PackageNotFoundError, version

try:
    # Written in package.xml only; setup.py gives it to the installed distribution.
    __version__ = version("huygens_ros")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
