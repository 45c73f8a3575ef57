"""ROS 2 parameter files: read, check, and merge what the launcher adds."""

from __future__ import annotations

import math
from pathlib import Path

import yaml

from huygens_ros.errors import ConfigError, ParameterError
from huygens_ros.params import PAPER_OMEGA, ClockParams

WILDCARD = "/**"
NODES = ("photogate", "analyzer", "player")

# The parameters each node declares, with the type ROS will insist on.
CLOCK_PARAMS = {
    "omega": float, "mu": float, "h": float, "alpha": float, "initial_phase": float,
    "amplitude": float, "noise": float, "seed": int, "stop_at_period": int, "stop_mode": str,
    "coupling": list, "positions": list, "sound_speed": float, "peer_lease": float,
    "flow_lead": float, "startup_timeout": float, "use_sim_time": bool, "motion_every": int,
    "quiet_time": float, "impact_promises": bool, "loss_timeout": float,
}
PHOTOGATE_PARAMS = {
    "gate": float, "timing_uncertainty": float, "resolution": float, "seed": int,
    "peer_lease": float, "startup_timeout": float, "use_sim_time": bool, "loss_timeout": float,
}
ANALYZER_PARAMS = {
    "window": int, "peer_lease": float, "flow_lead": float, "use_sim_time": bool,
    "loss_timeout": float,
}


def load(path: Path | None, clocks: int) -> dict[str, dict[str, object]]:
    """{node name: parameters} from a ROS 2 parameter file, checked against what we declare."""
    if path is None:
        return {}
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"config file {path} cannot be read: {e}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ConfigError(f"config file {path} is not valid YAML{where}") from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ConfigError(f"config file {path}: top level must map node names to sections")
    names = {f"clock_{k + 1}" for k in range(clocks)}
    out: dict[str, dict[str, object]] = {}
    for node, section in doc.items():
        key = str(node).lstrip("/") if node != WILDCARD else WILDCARD
        if key not in names and key not in NODES and key != WILDCARD:
            raise ConfigError(
                f"config file {path}: unknown section '{node}' (expected clock_1..clock_{clocks}, "
                "photogate, analyzer or /**)")
        if not isinstance(section, dict) or set(section) != {"ros__parameters"}:
            raise ConfigError(
                f"config file {path}: section '{node}' must hold only ros__parameters")
        values = section["ros__parameters"] or {}
        if not isinstance(values, dict):
            raise ConfigError(f"config file {path}: '{node}.ros__parameters' must be a mapping")
        known = _known(key)
        for name, value in values.items():
            if known is not None and name not in known:
                raise ConfigError(f"config file {path}: '{node}' has unknown parameter '{name}'")
            _check_type(path, key, name, value, known)
        out[key] = dict(values)
    return out


def _known(node: str) -> dict[str, type] | None:
    if node == WILDCARD:
        return {**ANALYZER_PARAMS, **PHOTOGATE_PARAMS, **CLOCK_PARAMS}
    if node.startswith("clock_"):
        return CLOCK_PARAMS
    return {"photogate": PHOTOGATE_PARAMS, "analyzer": ANALYZER_PARAMS}.get(node)


def _check_type(path: Path, node: str, name: str, value: object, known: dict | None) -> None:
    want = (known or {}).get(name)
    if want is None:
        return
    ok = isinstance(value, want) and not (want is int and isinstance(value, bool))
    if want is float and isinstance(value, int) and not isinstance(value, bool):
        ok = True
    if not ok:
        raise ConfigError(
            f"config file {path}: '{node}.{name}' = {value!r} must be a {want.__name__}")


def node_params(cfg: dict[str, dict[str, object]], node: str) -> dict[str, object]:
    """What one node gets: the wildcard section, overridden by its own."""
    merged = dict(cfg.get(WILDCARD, {}))
    known = _known(node)
    if known is not None:
        merged = {k: v for k, v in merged.items() if k in known}
    merged.update(cfg.get(node, {}))
    return merged


def clock_params(values: dict[str, object]) -> ClockParams:
    """Validate a clock's section with the core's own checks (same errors as the node)."""
    amp = float(values.get("amplitude", 0.0))  # type: ignore[arg-type]
    try:
        return ClockParams(
            omega=float(values.get("omega", PAPER_OMEGA)),  # type: ignore[arg-type]
            mu=float(values.get("mu", 2.54e-3)),  # type: ignore[arg-type]
            h=float(values.get("h", 0.032)),  # type: ignore[arg-type]
            initial_phase=float(values.get("initial_phase", 0.0)),  # type: ignore[arg-type]
            amplitude=amp if amp > 0.0 else None,
            noise=float(values.get("noise", 0.0)),  # type: ignore[arg-type]
            stop_at_period=int(values.get("stop_at_period", 0)),  # type: ignore[arg-type]
            stop_mode=str(values.get("stop_mode", "hold")),
        )
    except ParameterError:
        raise
    except (TypeError, ValueError) as e:
        raise ConfigError(f"clock parameters: {e}") from None


def write(path: Path, params: dict[str, dict[str, object]]) -> None:
    """A ROS 2 parameter file for the run (every value typed as the nodes declare it)."""
    doc = {node: {"ros__parameters": values} for node, values in params.items()}
    path.write_text(yaml.safe_dump(doc, sort_keys=True))


def finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise ParameterError(name, value, "a finite number")
    return value
