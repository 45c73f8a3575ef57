"""Writing a parameter file in a test and checking how config.load refuses it."""

from __future__ import annotations

from pathlib import Path

import pytest

from huygens_ros.errors import ConfigError
from huygens_ros.ros import config


def write(tmp_path: Path, text: str, name: str = "params.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def refused(tmp_path: Path, text: str, *words: str, clocks: int = 2) -> str:
    """config.load refuses the file in one line that names it and says each of `words`."""
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        config.load(path, clocks)
    message = str(e.value)
    assert "\n" not in message and str(path) in message, message
    for w in words:
        assert w in message, message
    return message
