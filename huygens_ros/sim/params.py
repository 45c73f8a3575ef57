"""Parameters of the clocks and the wall, validated, with the paper's unit conversions."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, TypedDict, Unpack

import numpy as np
import numpy.typing as npt

from huygens_ros.errors import ParameterError

SECONDS_PER_DAY = 86400.0
SOUND_SPEED_ALUMINIUM = 6420.0  # m/s, the paper's value for the rig's optical rail

# The paper's fixed simulation parameters (Results section).
PAPER_MU = 2.54e-3
PAPER_H = 0.032
PAPER_OMEGA = 4.48799
PAPER_T0 = 0.8 * math.pi
PAPER_RHO = 0.093
PAPER_ALPHA = 7e-4

StopMode = Literal["hold", "run_down"]
STOP_MODES: tuple[StopMode, ...] = ("hold", "run_down")


def eps_from_period_difference(dt: float, period: float) -> float:
    """Detuning from dt, half the period difference (paper: eps = 2*pi*dt/T^2)."""
    return 2.0 * math.pi * dt / period**2


def seconds_per_day_from_eps(eps: float, omega: float) -> float:
    """Seconds the fast clock gains on the slow one per day.

    The clocks' periods differ by 2*dt = 2*eps*T^2/(2*pi) to first order, and a day
    holds 86400/T periods.  This reproduces the paper's 116 s/day for eps = 3e-3 and
    24.6 s/day for dt = 2e-4 s; its "2.9 s/day" for eps = 1.5e-4 is half of what the
    same conversion gives (5.8 s/day), i.e. one clock's gain on the mean period.
    """
    period = 2.0 * math.pi / omega
    return SECONDS_PER_DAY * 2.0 * eps * period / (2.0 * math.pi)


def eps_from_seconds_per_day(seconds: float, omega: float) -> float:
    """Inverse of :func:`seconds_per_day_from_eps`."""
    period = 2.0 * math.pi / omega
    return seconds * 2.0 * math.pi / (SECONDS_PER_DAY * 2.0 * period)


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(name, value, "a finite number")
    return value


@dataclass(frozen=True)
class ClockParams:
    """One pendulum clock.

    omega: natural angular frequency (rad/s), > 0.
    mu: dry friction coefficient (normalised acceleration), >= 0; with amplitude unset,
        0 < mu < h*omega/4, where the limit cycle v_f exists.
    h: escapement kick; each kick adds h^2/2 of normalised kinetic energy, > 0.
    initial_phase: the paper's phase at t = 0 (rad), 0 is just after a kick.
    amplitude: velocity just after the kick at t = 0; None means the limit cycle v_f.
    noise: rho, std (rad per cycle) of the phase noise the pair's phase difference gets;
        each clock draws N(0, (rho/sqrt 2)^2) once per cycle, see :mod:`huygens_ros.sim.pendulum`.
    stop_at_period: after this many kicks the clock stops (0 = never).
    stop_mode: "hold" (pendulum held at rest) or "run_down" (escapement stops driving).
    noise_common: std (rad per cycle) of a rotation common to every clock of the wall: the
        n-th draw of one stream of the run seed, added at pi of each clock's n-th cycle to
        its own draw (a disturbance of the wall or of the drive felt by all; docs/PHYSICS.md).
    """

    omega: float = PAPER_OMEGA
    mu: float = PAPER_MU
    h: float = PAPER_H
    initial_phase: float = 0.0
    amplitude: float | None = None
    noise: float = 0.0
    stop_at_period: int = 0
    stop_mode: StopMode = "hold"
    noise_common: float = 0.0

    def __post_init__(self) -> None:
        if _finite("omega", self.omega) <= 0.0:
            raise ParameterError("omega", self.omega, "> 0 rad/s")
        if _finite("mu", self.mu) < 0.0:
            raise ParameterError("mu", self.mu, ">= 0")
        if _finite("h", self.h) <= 0.0:
            raise ParameterError("h", self.h, "> 0")
        _finite("initial_phase", self.initial_phase)
        if self.amplitude is not None and _finite("amplitude", self.amplitude) <= 0.0:
            raise ParameterError("amplitude", self.amplitude, "> 0 (or unset for v_f)")
        if _finite("noise", self.noise) < 0.0:
            raise ParameterError("noise", self.noise, ">= 0 rad per cycle")
        if _finite("noise_common", self.noise_common) < 0.0:
            raise ParameterError("noise_common", self.noise_common, ">= 0 rad per cycle")
        if int(self.stop_at_period) != self.stop_at_period or self.stop_at_period < 0:
            raise ParameterError("stop_at_period", self.stop_at_period, "an integer >= 0")
        if self.stop_mode not in STOP_MODES:
            raise ParameterError("stop_mode", self.stop_mode, f"one of {', '.join(STOP_MODES)}")
        if self.amplitude is None and not 0.0 < self.mu < self.h * self.omega / 4.0:
            # v_f is the kick map's fixed point only while the swing it starts reaches the
            # next kick: v_f - 4*mu/omega > 0, i.e. 0 < mu < h*omega/4 (mu = 0: no limit).
            raise ParameterError("mu", self.mu, f"> 0 and < h*omega/4 = "
                                 f"{self.h * self.omega / 4.0:.6g} for the limit cycle v_f "
                                 "(amplitude unset)")

    @property
    def period(self) -> float:
        return 2.0 * math.pi / self.omega

    @property
    def v_f(self) -> float:
        """Velocity just after the kick on the limit cycle (the paper's fixed point)."""
        return self.h**2 * self.omega / (8.0 * self.mu) + 2.0 * self.mu / self.omega


# Its own __init__: `delay` may be left out (zero), yet is always a matrix once made.
@dataclass(frozen=True, init=False)
class WallParams:
    """The wall: who knocks whom, and how late.

    alpha: N x N matrix; a kick of clock j changes the velocity of clock i by -alpha[i][j].
        The diagonal must be zero.
    delay: N x N matrix of propagation delays (s) from j to i, >= 0; None means zero.
    """

    alpha: np.ndarray
    delay: np.ndarray

    def __init__(self, alpha: npt.ArrayLike, delay: npt.ArrayLike | None = None) -> None:
        alpha = np.array(alpha, dtype=float)
        n = alpha.shape[0] if alpha.ndim == 2 else 0
        if alpha.ndim != 2 or alpha.shape != (n, n):
            raise ParameterError("alpha", alpha.shape, "a square N x N matrix")
        if n < 2:
            raise ParameterError("clocks", n, ">= 2")
        if not np.all(np.isfinite(alpha)):
            raise ParameterError("alpha", alpha.tolist(), "finite numbers (no NaN or inf)")
        if np.any(np.diag(alpha) != 0.0):
            raise ParameterError("alpha", np.diag(alpha).tolist(), "zero on the diagonal")
        delay = np.zeros((n, n)) if delay is None else np.array(delay, dtype=float)
        if delay.shape != (n, n):
            raise ParameterError("delay", delay.shape, f"a {n} x {n} matrix")
        if not np.all(np.isfinite(delay)) or np.any(delay < 0.0):
            raise ParameterError("delay", delay.tolist(), "finite numbers >= 0 s")
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "delay", delay)

    @property
    def size(self) -> int:
        return int(self.alpha.shape[0])

    @classmethod
    def uniform(cls, n: int, alpha: float, *, delay: float = 0.0) -> WallParams:
        """Every clock knocks every other one equally (the paper's case for n = 2)."""
        if int(n) != n or n < 2:
            raise ParameterError("clocks", n, "an integer >= 2")
        a = np.full((n, n), _finite("alpha", alpha))
        np.fill_diagonal(a, 0.0)
        d = np.full((n, n), _finite("delay", delay))
        np.fill_diagonal(d, 0.0)
        return cls(alpha=a, delay=d)

    @classmethod
    def chain(cls, n: int, alpha: float) -> WallParams:
        """Clocks in a row; each knocks only its neighbours."""
        if int(n) != n or n < 2:
            raise ParameterError("clocks", n, "an integer >= 2")
        a = np.zeros((n, n))
        for i in range(n - 1):
            a[i, i + 1] = a[i + 1, i] = _finite("alpha", alpha)
        return cls(alpha=a)

    @classmethod
    def from_positions(
        cls, positions: list[float], alpha: float, *, sound_speed: float = SOUND_SPEED_ALUMINIUM
    ) -> WallParams:
        """Uniform coupling with delays |x_i - x_j| / sound_speed (clocks along a rail)."""
        if _finite("sound_speed", sound_speed) <= 0.0:
            raise ParameterError("sound_speed", sound_speed, "> 0 m/s")
        x = np.array([_finite("positions", p) for p in positions])
        wall = cls.uniform(len(x), alpha)
        return cls(alpha=wall.alpha, delay=np.abs(x[:, None] - x[None, :]) / sound_speed)


class ClockOptions(TypedDict, total=False):
    """ClockParams' fields but omega, as keyword arguments."""

    mu: float
    h: float
    initial_phase: float
    amplitude: float | None
    noise: float
    stop_at_period: int
    stop_mode: StopMode
    noise_common: float


def detuned_pair(
    omega: float, eps: float, **clock: Unpack[ClockOptions]
) -> tuple[ClockParams, ClockParams]:
    """The paper's pair: omega_1 = omega + eps (the faster), omega_2 = omega - eps."""
    return (
        ClockParams(omega=omega + eps, **clock),
        ClockParams(omega=omega - eps, **clock),
    )
