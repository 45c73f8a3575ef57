"""ROS 2 parameter files for the rig: read as its nodes read them, checked, merged, written.

Reading is param_file's (rcl's own rules); here is the rig's side: which sections reach
which of its nodes (all in namespace /), which parameters each node declares and with
what type, and the ranges a run can use (check_run), so that a bad file is refused with one
line before any node starts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

from huygens_ros.errors import ConfigError, ParameterError
from huygens_ros.ros import param_file
from huygens_ros.sim.params import (
    PAPER_H,
    PAPER_MU,
    PAPER_OMEGA,
    SOUND_SPEED_ALUMINIUM,
    STOP_MODES,
    ClockParams,
)

WILDCARD = "/**"
NODES = ("photogate", "analyzer", "player")

# The parameters each node declares, with the type ROS will insist on (list: doubles).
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


class Config(dict[str, dict[str, object]]):
    """{section: parameters} in file order (later sections win), and where each came from."""

    def __init__(self, source: str = "") -> None:
        super().__init__()
        self.source = source
        self.lines: dict[tuple[str, str], int] = {}


def load(path: Path | None, clocks: int) -> Config:
    """{section: parameters} of a ROS 2 parameter file, read as the nodes read it.

    Sections are keyed by node name ("clock_1", "/clock_1" -> "clock_1") or by their
    pattern ("/**", "/*", ...).  Every value has the type the nodes declare (an integer
    given for a double is made a double, as the launcher writes it), and the whole run is
    checked (check_run) before this returns.
    """
    if path is None:
        return Config()
    source = str(path)
    out = Config(source)
    names = [f"clock_{k + 1}" for k in range(clocks)] + list(NODES)
    for s in param_file.read(path):
        targets = [n for n in names if param_file.applies(s.name, "/" + n)]
        if not targets:
            raise ConfigError(
                f"config file {path} line {s.line}: unknown section '{s.name}' (expected "
                f"clock_1..clock_{clocks}, photogate, analyzer or /**, in namespace /)")
        key = _key(s.name, targets)  # unique: param_file refuses a node named twice
        known = _known_for(targets)
        values: dict[str, object] = {}
        for name, value in s.params.items():
            where = f"config file {path} line {s.lines[name]}: '{key}"
            if known is not None and name not in known:
                raise ConfigError(f"{where}' has unknown parameter '{name}'")
            values[name] = _typed(f"{where}.{name}'", value, (known or {}).get(name))
            out.lines[(key, name)] = s.lines[name]
        out[key] = values
    check_run(out, clocks)
    return out


def _key(name: str, targets: list[str]) -> str:
    full = name if name.startswith("/") else "/" + name
    return targets[0] if len(targets) == 1 and full == "/" + targets[0] else full


def declared(node: str) -> dict[str, type] | None:
    """The parameters a rig node declares, with their types (None: not checked here)."""
    return _known(node)


def _known(node: str) -> dict[str, type] | None:
    if node == WILDCARD:
        return {**ANALYZER_PARAMS, **PHOTOGATE_PARAMS, **CLOCK_PARAMS}
    if node.startswith("clock_"):
        return CLOCK_PARAMS
    return {"photogate": PHOTOGATE_PARAMS, "analyzer": ANALYZER_PARAMS}.get(node)


def _known_for(targets: list[str]) -> dict[str, type] | None:
    """What a section may hold: what any of its rig nodes declares (None: not checked, for
    a section that reaches only nodes `run` does not start)."""
    declared = [k for k in map(_known, targets) if k is not None]
    if not declared:
        return None
    out: dict[str, type] = {}
    for known in declared:
        out.update(known)
    return out


def _typed(where: str, value: object, want: type | None) -> object:
    """value as the node declares it, or a ConfigError naming what ROS reads there."""
    if want is None:
        return value
    got = param_file.kind(value)
    if want is float and got in ("double", "integer"):
        return float(value)  # type: ignore[arg-type]
    if want is list and got in ("double list", "integer list"):
        return [float(v) for v in value]  # type: ignore[attr-defined]
    ok = {int: "integer", bool: "bool", str: "string"}.get(want) == got
    if not ok:
        name = "list of numbers" if want is list else want.__name__
        what = f"must be a {name}; ROS 2 reads it as a {got}"
        raise ConfigError(f"{where} = {value!r} {what}")
    return value


def node_params(cfg: Mapping[str, Mapping[str, object]], node: str) -> dict[str, object]:
    """What one node gets: every section that reaches it, in file order (as rcl applies
    them: a later section wins), limited to the parameters the node declares."""
    known = _known(node)
    merged: dict[str, object] = {}
    for key, values in cfg.items():
        if param_file.applies(key, "/" + node):
            merged.update({k: list(v) if isinstance(v, list) else v
                           for k, v in values.items() if known is None or k in known})
    return merged


def clock_params(values: Mapping[str, object]) -> ClockParams:
    """Validate a clock's section with the core's own checks (same errors as the node)."""
    try:
        amp = float(values.get("amplitude", 0.0))  # type: ignore[arg-type]
        if not amp >= 0.0 or math.isinf(amp):  # NaN fails >= too
            raise ParameterError("amplitude", amp, ">= 0 (0 = the limit cycle v_f)")
        return ClockParams(
            omega=float(values.get("omega", PAPER_OMEGA)),  # type: ignore[arg-type]
            mu=float(values.get("mu", PAPER_MU)),  # type: ignore[arg-type]
            h=float(values.get("h", PAPER_H)),  # type: ignore[arg-type]
            initial_phase=float(values.get("initial_phase", 0.0)),  # type: ignore[arg-type]
            amplitude=amp if amp > 0.0 else None,
            noise=float(values.get("noise", 0.0)),  # type: ignore[arg-type]
            stop_at_period=int(values.get("stop_at_period", 0)),  # type: ignore[arg-type]
            stop_mode=str(values.get("stop_mode", "hold")),
        )
    except ParameterError:
        raise
    except (TypeError, ValueError, OverflowError) as e:
        raise ConfigError(f"clock parameters: {e}") from None


def write(path: Path, params: dict[str, dict[str, object]]) -> None:
    """A ROS 2 parameter file for the run that rcl reads back as exactly these values."""
    param_file.write(path, params)


def finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise ParameterError(name, value, "a finite number")
    return value


# -- the run's ranges -------------------------------------------------------------------------
def check_run(cfg: Mapping[str, Mapping[str, object]], clocks: int) -> dict[str, ClockParams]:
    """Check every node's parameters for a run of `clocks` clocks before anything starts.

    Returns each clock's core parameters.  Raises ConfigError naming the file, the line,
    the node's parameter ('clock_1.alpha') and what is valid.  `cfg` is load()'s result
    (or any {section: parameters} with the declared types).
    """
    _all_finite(cfg)
    cores: dict[str, ClockParams] = {}
    for k in range(clocks):
        node = f"clock_{k + 1}"
        values = node_params(cfg, node)
        with _named(cfg, node):
            cores[node] = clock_params(values)
            _check_clock(values, cores[node], clocks)
    with _named(cfg, "photogate"):
        _check_photogate(node_params(cfg, "photogate"))
    with _named(cfg, "analyzer"):
        _check_analyzer(node_params(cfg, "analyzer"))
    return cores


class _named:
    """Turns a ParameterError raised for one node into a ConfigError naming file and line."""

    def __init__(self, cfg: Mapping[str, Mapping[str, object]], node: str) -> None:
        self.cfg = cfg
        self.node = node

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: type | None, e: BaseException | None, tb: object) -> bool:
        if not isinstance(e, ParameterError):
            return False
        raise ConfigError(f"{_where(self.cfg, self.node, e.name)}'{self.node}.{e.name}' = "
                          f"{e.value!r} is invalid: must be {e.valid}") from None


def _where(cfg: Mapping[str, Mapping[str, object]], node: str, name: str) -> str:
    """'config file F line N: ' for the section that gave node its value, else ''."""
    source = getattr(cfg, "source", "")
    lines = getattr(cfg, "lines", {})
    line = None
    for key, values in cfg.items():
        if name in values and param_file.applies(key, "/" + node):
            line = lines.get((key, name), line)
    if not source:
        return ""
    return f"config file {source} line {line}: " if line else f"config file {source}: "


def _all_finite(cfg: Mapping[str, Mapping[str, object]]) -> None:
    source = getattr(cfg, "source", "")
    lines = getattr(cfg, "lines", {})
    for key, values in cfg.items():
        for name, value in values.items():
            items = value if isinstance(value, list) else [value]
            if any(isinstance(v, float) and not math.isfinite(v) for v in items):
                line = lines.get((key, name))
                where = f"config file {source} line {line}: " if source and line else ""
                raise ConfigError(f"{where}'{key}.{name}' = {value!r} is invalid: must be "
                                  "finite (no NaN or inf)")


def _require(name: str, value: object, ok: bool, valid: str) -> None:
    if not ok:
        raise ParameterError(name, value, valid)


def _positive(values: Mapping[str, object], name: str, default: float, unit: str) -> None:
    value = float(values.get(name, default))  # type: ignore[arg-type]
    _require(name, value, value > 0.0, f"> 0{unit}")


def _check_clock(values: Mapping[str, object], core: ClockParams, n: int) -> None:
    # The clock must be able to swing.  Each turning point costs the swing 2*mu/omega of
    # velocity, so a cycle from one kick to the next costs 4*mu/omega; the kick restores
    # it only while v_f - 4*mu/omega = h^2*omega/(8*mu) - 2*mu/omega > 0, i.e.
    # mu < h*omega/4 (else the pendulum stops before its first kick and the paper's theory,
    # which divides by mu and by that velocity, has no answer).  mu = 0 has no limit cycle.
    limit = core.h * core.omega / 4.0
    _require("mu", core.mu, 0.0 < core.mu < limit,
             f"> 0 and < h*omega/4 = {limit:.6g} (else the clock cannot keep swinging)")
    if core.amplitude is not None:
        # The same loss: a smaller start stops before the first kick.
        loss = 4.0 * core.mu / core.omega
        _require("amplitude", core.amplitude, core.amplitude > loss,
                 f"0 (the limit cycle v_f) or > 4*mu/omega = {loss:.6g}, what one swing "
                 "loses to friction")
    _require("stop_mode", core.stop_mode, core.stop_mode in STOP_MODES,
             f"one of {', '.join(STOP_MODES)}")
    seed = int(values.get("seed", 0))  # type: ignore[call-overload]
    _require("seed", seed, seed >= 0, "an integer >= 0")
    every = int(values.get("motion_every", 8))  # type: ignore[call-overload]
    _require("motion_every", every, every >= 1, "an integer >= 1 (kicks)")
    _positive(values, "sound_speed", SOUND_SPEED_ALUMINIUM, " m/s")
    for name, default in (("peer_lease", 1.0), ("flow_lead", 100.0), ("startup_timeout", 30.0)):
        _positive(values, name, default, " s")
    quiet = float(values.get("quiet_time", 0.002))  # type: ignore[arg-type]
    _require("quiet_time", quiet, 0.0 < quiet <= 1.0, "in (0, 1] s")
    _check_wall(values, n)


def _check_wall(values: Mapping[str, object], n: int) -> None:
    coupling = list(values.get("coupling", [0.0]))  # type: ignore[call-overload]
    if coupling != [0.0]:  # the node's "unset": alpha between every pair
        _require("coupling", coupling, len(coupling) == n * n,
                 f"{n * n} numbers: the {n} x {n} matrix row by row (or [0.0] for alpha)")
        diagonal = [coupling[i * n + i] for i in range(n)]
        _require("coupling", coupling, not any(diagonal),
                 "zero on the diagonal (a clock does not knock itself)")
    positions = list(values.get("positions", [0.0]))  # type: ignore[call-overload]
    if positions != [0.0]:
        _require("positions", positions, len(positions) == n,
                 f"{n} positions on the wall (m), one per clock (or [0.0] for all at 0)")


def _check_photogate(values: Mapping[str, object]) -> None:
    for name, default in (("timing_uncertainty", 1e-3), ("resolution", 0.0)):
        value = float(values.get(name, default))  # type: ignore[arg-type]
        _require(name, value, value >= 0.0, ">= 0 s (0 = none)")
    seed = int(values.get("seed", 0))  # type: ignore[call-overload]
    _require("seed", seed, seed >= 0, "an integer >= 0")
    for name, default in (("peer_lease", 1.0), ("startup_timeout", 30.0)):
        _positive(values, name, default, " s")


def _check_analyzer(values: Mapping[str, object]) -> None:
    window = int(values.get("window", 1000))  # type: ignore[call-overload]
    _require("window", window, 1 <= window <= 100000, "an integer in 1..100000")
    for name, default in (("peer_lease", 1.0), ("flow_lead", 100.0)):
        _positive(values, name, default, " s")
