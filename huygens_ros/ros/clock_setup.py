"""A clock node's parameters made into what its lockstep process needs, checked as a whole.

The table (parameters.CLOCK) checks each value alone; here are the rules across values
(friction against the kick, a start that reaches its first kick, the coupling matrix's
shape, travel times) and the assembly: the core's ClockParams, this clock's row of the
coupling, the wall's delays, the run's reference period.  The launcher runs check_clock
on every clock's section before anything starts; the node runs clock_setup.  Pure: no
rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from huygens_ros.errors import ParameterError
from huygens_ros.ros import parameters
from huygens_ros.ros.parameters import Values
from huygens_ros.sim.lockstep import check_delays
from huygens_ros.sim.params import STOP_MODES, ClockParams, StopMode

UNSET = [0.0]  # coupling / positions: a double array cannot be declared empty


@dataclass(frozen=True)
class ClockSetup:
    """What ClockNode runs with: clock `index` of `clocks`."""

    index: int
    clocks: int
    core: ClockParams
    alpha: list[float]  # alpha[j]: j's kick changes this clock's velocity by -alpha[j]
    delay: list[list[float]]  # delay[i][j]: travel time from j to i (s), the whole wall
    seed: int
    periods: int
    reference_period: float
    motion_every: int
    impact_promises: bool
    rate: float
    flow_lead: float
    peer_lease: float
    loss_timeout: float
    startup_timeout: float
    quiet_time: float
    with_photogate: bool
    with_analyzer: bool
    with_scene: bool = False


def core_params(values: Values) -> ClockParams:
    """The core's clock; an amplitude of 0 is the limit cycle (None)."""
    amplitude = values.number("amplitude")
    return ClockParams(
        omega=values.number("omega"), mu=values.number("mu"), h=values.number("h"),
        initial_phase=values.number("initial_phase"),
        amplitude=amplitude if amplitude > 0.0 else None, noise=values.number("noise"),
        stop_at_period=values.integer("stop_at_period"), stop_mode=stop_mode(values),
        noise_common=values.number("noise_common"))


def stop_mode(values: Values) -> StopMode:
    """The table's check has already held the text to one of STOP_MODES."""
    mode = values.text("stop_mode")
    for known in STOP_MODES:
        if mode == known:
            return known
    raise ParameterError("stop_mode", mode, f"one of {', '.join(STOP_MODES)}")


def coupling_matrix(values: Values, n: int) -> list[list[float]]:
    """alpha[i][j]: the coupling given row by row, else alpha between every pair."""
    coupling = values.numbers("coupling")
    if coupling == UNSET:
        alpha = values.number("alpha")
        return [[0.0 if i == j else alpha for j in range(n)] for i in range(n)]
    return [coupling[i * n:(i + 1) * n] for i in range(n)]


def wall_delays(values: Values, n: int) -> list[list[float]]:
    positions = values.numbers("positions")
    if positions == UNSET:
        positions = [0.0] * n
    sound = values.number("sound_speed")
    return [[abs(a - b) / sound for b in positions] for a in positions]


def _require(name: str, value: object, ok: bool, valid: str) -> None:
    if not ok:
        raise ParameterError(name, value, valid)


def _check_swing(values: Values) -> None:
    """The clock reaches its first kick and keeps kicking (else it would hold every other
    clock of the lockstep at t = 0 for ever); test_parameters checks the simulation agrees."""
    # Each turning point costs the swing 2*mu/omega of velocity, so a cycle from one kick
    # to the next costs 4*mu/omega; the kick restores it only while v_f - 4*mu/omega =
    # h^2*omega/(8*mu) - 2*mu/omega > 0, i.e. mu < h*omega/4 (else the pendulum stops
    # before its first kick and the paper's theory, which divides by mu and by that
    # velocity, has no answer).  mu = 0 has no limit cycle.
    mu, h, omega = values.number("mu"), values.number("h"), values.number("omega")
    limit = h * omega / 4.0
    _require("mu", mu, 0.0 < mu < limit,
             f"> 0 and < h*omega/4 = {limit:.6g} (else the clock cannot keep swinging)")
    amplitude = values.number("amplitude")
    loss = 4.0 * mu / omega
    # The same loss: a smaller start stops before the first kick.
    _require("amplitude", amplitude, amplitude == 0.0 or amplitude > loss,
             f"0 (the limit cycle v_f) or > 4*mu/omega = {loss:.6g}, what one swing "
             "loses to friction")


def _check_wall(values: Values, n: int) -> None:
    coupling = values.numbers("coupling")
    if coupling != UNSET:
        _require("coupling", coupling, len(coupling) == n * n,
                 f"{n * n} numbers: the {n} x {n} matrix row by row (or [0.0] for alpha)")
        _require("coupling", coupling, not any(coupling[i * n + i] for i in range(n)),
                 "zero on the diagonal (a clock does not knock itself)")
    positions = values.numbers("positions")
    if positions != UNSET:
        _require("positions", positions, len(positions) == n,
                 f"{n} positions on the wall (m), one per clock (or [0.0] for all at 0)")
    check_delays(wall_delays(values, n))


def check_clock(given: Mapping[str, object], *, clocks: int) -> ClockParams:
    """Every rule a clock of a run of `clocks` clocks obeys; returns its core parameters.

    `given`: the values set (the rest are the table's defaults).  Raises ParameterError
    naming the parameter and what is valid.
    """
    values = parameters.check(parameters.CLOCK, given)
    _check_swing(values)
    core = core_params(values)
    _check_wall(values, clocks)
    _check_lead(values, core.period)
    return core


def _check_lead(values: Values, period: float) -> None:
    """The analyzer acks as far as every clock's motion has come, and a clock sends its
    motion every motion_every kicks: a lead shorter than that gap holds the run for ever."""
    lead, every = values.number("flow_lead"), values.integer("motion_every")
    gap = (every + 1) * period
    _require("flow_lead", lead, lead > gap,
             f"> (motion_every + 1) periods of the clock = {gap:.6g} s (the analyzer acks "
             "only as far as every clock's motion has come)")


def clock_setup(given: Mapping[str, object], *, index: int) -> ClockSetup:
    """Clock `index` (0-based) of the run its parameters describe, checked."""
    values = parameters.check(parameters.CLOCK, given)
    n = values.integer("clocks")
    core = check_clock(given, clocks=n)
    periods = values.integer("periods")
    reference = values.number("reference_period")
    if periods and reference <= 0.0:
        # clock_1 counts the run's end in its own periods; the others run until told.
        reference = core.period if index == 0 else 0.0
    delay = wall_delays(values, n)
    return ClockSetup(
        index=index, clocks=n, core=core, alpha=coupling_matrix(values, n)[index],
        delay=delay, seed=values.integer("seed"), periods=periods,
        reference_period=reference, motion_every=values.integer("motion_every"),
        impact_promises=values.flag("impact_promises"), rate=values.number("rate"),
        flow_lead=values.number("flow_lead"), peer_lease=values.number("peer_lease"),
        loss_timeout=values.number("loss_timeout"),
        startup_timeout=values.number("startup_timeout"),
        quiet_time=values.number("quiet_time"), with_photogate=values.flag("with_photogate"),
        with_analyzer=values.flag("with_analyzer"), with_scene=values.flag("with_scene"))
