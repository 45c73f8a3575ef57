"""The nodes' parameter checks as pure functions, so the launcher can run them first.

Each one refuses what the node it mirrors would refuse (the same names, the same valid
ranges in the message), and a few values a node would only trip over later (a negative
timeout, an infinite timing error).  Nothing here needs ROS.
"""

from __future__ import annotations

import math

import numpy as np

from huygens_ros.errors import ParameterError, SimulationError
from huygens_ros.sim.lockstep import check_delays
from huygens_ros.sim.params import SOUND_SPEED_ALUMINIUM, ClockParams


def _number(values: dict[str, object], name: str, default: float) -> float:
    value = values.get(name, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, value, "a number")
    return float(value)


def _require(name: str, value: object, ok: bool, valid: str) -> None:
    if not ok or (isinstance(value, float) and math.isnan(value)):
        raise ParameterError(name, value, valid)


def _positive(values: dict[str, object], name: str, default: float, unit: str) -> float:
    v = _number(values, name, default)
    _require(name, v, math.isfinite(v) and v > 0.0, f"a finite number > 0{unit}")
    return v


def _seed(values: dict[str, object]) -> None:
    seed = values.get("seed", 0)
    _require("seed", seed, isinstance(seed, int) and seed >= 0, "an integer >= 0")


def clock(values: dict[str, object], core: ClockParams, *, clocks: int) -> None:
    """What ClockNode checks beyond `core` (already built by config.clock_params)."""
    if core.amplitude is None:
        # The limit cycle's amplitude divides by mu: without friction there is none.
        _require("mu", core.mu, core.mu > 0.0, "> 0 unless an amplitude is given")
    alpha = _number(values, "alpha", 7e-4)
    _require("alpha", alpha, math.isfinite(alpha), "a finite number")
    _seed(values)
    every = values.get("motion_every", 8)
    _require("motion_every", every, isinstance(every, int) and every >= 1,
             "an integer >= 1 (kicks)")
    _positive(values, "peer_lease", 1.0, " s")
    _positive(values, "flow_lead", 100.0, " s")
    _positive(values, "startup_timeout", 30.0, " s")
    quiet = _number(values, "quiet_time", 0.002)
    _require("quiet_time", quiet, 0.0 < quiet <= 1.0, "in (0, 1] s")
    sound = _number(values, "sound_speed", SOUND_SPEED_ALUMINIUM)
    _require("sound_speed", sound, sound > 0.0, "> 0 m/s")
    coupling = list(values.get("coupling", [0.0]))  # type: ignore[call-overload]
    if coupling != [0.0]:
        ok = len(coupling) == clocks * clocks and all(
            isinstance(a, (int, float)) and math.isfinite(a) for a in coupling)
        _require("coupling", coupling, ok, f"{clocks * clocks} finite numbers (row-major)")
    positions = list(values.get("positions", [0.0]))  # type: ignore[call-overload]
    if positions == [0.0]:
        positions = [0.0] * clocks
    ok = len(positions) == clocks and all(
        isinstance(x, (int, float)) and math.isfinite(x) for x in positions)
    _require("positions", positions, ok, f"{clocks} finite positions on the wall (m)")
    check_delays([[abs(a - b) / sound for b in positions] for a in positions])
    _swings(core)


def _swings(core: ClockParams) -> None:
    """The clock, left to itself, reaches its first kick.

    One that never does (friction too strong for the escapement, or a start at rest)
    would hold every other clock of the lockstep at t = 0 for ever.
    """
    from huygens_ros.sim.pendulum import INF, Pendulum

    try:
        pendulum = Pendulum(core, rng=np.random.default_rng(0))
    except SimulationError as e:
        raise ParameterError("initial_phase", core.initial_phase, f"a swinging start ({e})") \
            from None
    if pendulum.next_kick_time() == INF:
        raise ParameterError("mu", core.mu, f"small enough that the kick (h = {core.h:g}) keeps "
                             "the pendulum swinging: with this friction it never kicks")


def photogate(values: dict[str, object]) -> None:
    """What PhotogateNode checks, and a finite timing error (an infinite one has no stamp)."""
    gate = _number(values, "gate", 0.0)
    _require("gate", gate, math.isfinite(gate), "a finite position (normalised q)")
    sigma = _number(values, "timing_uncertainty", 1e-3)
    _require("timing_uncertainty", sigma, math.isfinite(sigma) and sigma >= 0.0,
             "a finite number >= 0 s (0 = exact times)")
    res = _number(values, "resolution", 0.0)
    _require("resolution", res, math.isfinite(res) and res >= 0.0,
             "a finite number >= 0 s (0 = none)")
    _seed(values)
    _positive(values, "peer_lease", 1.0, " s")
    _positive(values, "startup_timeout", 30.0, " s")


def analyzer(values: dict[str, object]) -> None:
    """What AnalyzerNode checks of the values a user may set."""
    window = values.get("window", 1000)
    _require("window", window, isinstance(window, int) and 1 <= window <= 100000,
             "an integer in 1..100000")
    _positive(values, "peer_lease", 1.0, " s")
    _positive(values, "flow_lead", 100.0, " s")
