"""What calibrate writes: calibration.json and config.yaml, staged and renamed into place.

config.yaml is a ROS 2 parameter file written by the rig's own writer (rcl reads it back
as exactly these values) and read back with the launcher's checks before it is kept.
``noise_common`` goes into it only when the clocks declare that parameter (the run's
parameter table says so at run time) and a non-zero value was estimated.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

from huygens_ros.errors import ConfigError
from huygens_ros.lab import staging
from huygens_ros.lab.calibrate.data import CalibrationError
from huygens_ros.lab.calibrate.twin import Case
from huygens_ros.ros import config, parameters


def check_out(out: Path) -> None:
    staging.check_out(out, CalibrationError)


def staged(out: Path) -> AbstractContextManager[Path]:
    """The output directory, staged beside `out` and renamed to it if the block completes."""
    return staging.staged(out, suffix=".calibrating", error=CalibrationError)


def write_json(path: Path, data: dict[str, Any]) -> None:
    path.write_text(json.dumps(data, indent=2, allow_nan=False, default=_plain) + "\n")


def _plain(value: object) -> object:
    if hasattr(value, "tolist"):
        return value.tolist()  # numpy scalars and arrays
    raise TypeError(f"{type(value).__name__} is not JSON")


def knows_common_noise() -> bool:
    return "noise_common" in parameters.by_name(parameters.CLOCK)


def config_sections(case: Case, *, noise_common: float, seed: int = 1
                    ) -> dict[str, dict[str, object]]:
    everyone: dict[str, object] = {"mu": case.mu, "h": case.h, "alpha": case.alpha,
                                   "noise": case.rho, "seed": seed}
    if noise_common > 0.0 and knows_common_noise():
        everyone["noise_common"] = noise_common
    return {
        "/**": everyone,
        "clock_1": {"omega": case.omega + case.eps, "initial_phase": 0.0},
        "clock_2": {"omega": case.omega - case.eps, "initial_phase": case.phase2},
        "photogate": {"gate": 0.0, "timing_uncertainty": case.gate},
    }


def write_config(path: Path, case: Case, *, noise_common: float,
                 header: Callable[[], str] | None = None) -> None:
    """The calibrated case as a parameter file `huygens-rig run --config` takes."""
    config.write(path, config_sections(case, noise_common=noise_common))
    if header is not None:
        path.write_text(header() + path.read_text())
    try:
        config.load(path, 2)
    except ConfigError as exc:
        # The estimate left the range a run accepts (e.g. a clock that cannot swing).
        raise CalibrationError(f"the calibrated case is not a valid run: {exc}") from None
