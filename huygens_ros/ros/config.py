"""ROS 2 parameter files for the rig: read as its nodes read them, checked, merged, written.

Reading is param_file's (rcl's own rules); here is the rig's side: which sections reach
which of its nodes (all in namespace /), which parameters a file may set for each node
and with what type, and the run's check (check_run: the same rules the nodes apply, from
parameters.py and clock_setup.py), so that a bad file is refused with one line before any
node starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Literal

from huygens_ros.errors import ConfigError, ParameterError
from huygens_ros.ros import clock_setup, param_file, parameters
from huygens_ros.sim.params import ClockParams

WILDCARD = "/**"
NODES = ("photogate", "analyzer", "player")

# What a parameter file may set for each node, with the type ROS will insist on (list:
# doubles); the launcher sets the rest (see parameters.py).
CLOCK_PARAMS = parameters.config_types(parameters.CLOCK)
PHOTOGATE_PARAMS = parameters.config_types(parameters.PHOTOGATE)
ANALYZER_PARAMS = parameters.config_types(parameters.ANALYZER)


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
    """A clock's core parameters from its section, each value checked by its table's rule
    (the node's own errors); a value of the wrong type is a ConfigError."""
    typed = {name: _typed(f"clock parameters: '{name}'", value, CLOCK_PARAMS.get(name))
             for name, value in values.items()}
    return clock_setup.core_params(parameters.check(parameters.CLOCK, typed))


def write(path: Path, params: dict[str, dict[str, object]]) -> None:
    """A ROS 2 parameter file for the run that rcl reads back as exactly these values."""
    param_file.write(path, params)


# -- the run's ranges -------------------------------------------------------------------------
def check_run(cfg: Mapping[str, Mapping[str, object]], clocks: int) -> dict[str, ClockParams]:
    """Check every node's parameters for a run of `clocks` clocks before anything starts.

    Returns each clock's core parameters.  Raises ConfigError naming the file, the line,
    the node's parameter ('clock_1.alpha') and what is valid.  `cfg` is load()'s result
    (or any {section: parameters} with the declared types).
    """
    cores: dict[str, ClockParams] = {}
    for k in range(clocks):
        node = f"clock_{k + 1}"
        with _named(cfg, node):
            cores[node] = clock_setup.check_clock(node_params(cfg, node), clocks=clocks)
    with _named(cfg, "photogate"):
        parameters.check(parameters.PHOTOGATE, node_params(cfg, "photogate"))
    with _named(cfg, "analyzer"):
        parameters.check(parameters.ANALYZER, node_params(cfg, "analyzer"))
    return cores


class _named:
    """Turns a ParameterError raised for one node into a ConfigError naming file and line."""

    def __init__(self, cfg: Mapping[str, Mapping[str, object]], node: str) -> None:
        self.cfg = cfg
        self.node = node

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: type[BaseException] | None, e: BaseException | None,
                 tb: TracebackType | None) -> Literal[False]:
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
