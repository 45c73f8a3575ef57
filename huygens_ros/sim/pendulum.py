"""One Andronov clock, advanced exactly from event to event.

The pendulum obeys q'' + mu*sign(q') + omega^2*q = 0.  Between events it moves on a
circle in the plane (x, y) = (omega*(q - centre), q'), centre = -mu/omega^2 while
q' > 0 and +mu/omega^2 while q' < 0.  We keep the state in polar form: the paper's
phase theta (measured from the +y axis towards +x, so a free clock has theta = omega*t)
and the radius R.  theta alone says which arc we are on:

    [0, pi/2) and [3pi/2, 2pi): moving up,   centre -mu/omega^2
    [pi/2, 3pi/2):               moving down, centre +mu/omega^2

Boundaries: pi/2 and 3pi/2 are turning points (friction changes side, so R loses
2*mu/omega and theta is unchanged); 2pi is the escapement (R -> sqrt(R^2 + h^2)).
Phase noise, when on, is applied at pi, mid-swing and far from every other boundary: the
clock's own draw, plus the wall's common draw of this cycle number (``noise_common``).
No step size appears anywhere: every event time is a closed form.
"""

from __future__ import annotations

import math

import numpy as np

from huygens_ros.errors import SimulationError
from huygens_ros.sim.params import ClockParams

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
PI = math.pi
THREE_HALF_PI = 1.5 * math.pi
INF = math.inf

# Keeps a noise rotation inside the middle arc (a 17-sigma draw at the paper's rho).
NOISE_CAP = HALF_PI * (1.0 - 1e-9)
_NOISE_BLOCK = 1024
# The common stream's second seed word: no clock has this index (clock_rng's).
COMMON_TAG = 2**32 - 1


class Pendulum:
    """Exact event-driven state of one clock.

    The state is kept at the last event only: (t, theta, R) plus the noise rotation still
    due at pi in this cycle.  `rng` is the clock's own noise stream; `common` the wall's
    (:func:`common_rng`), of which cycle n takes draw n, so every clock, in whatever
    process, gets the same rotation in its n-th cycle.  Turning points between events are
    closed forms, so a free cycle costs one kick.  ``kick`` and ``impulse`` are the only
    events; the wall orders them (kicks before impulses at one instant).
    """

    __slots__ = (
        "omega", "mu", "h", "c", "loss", "t", "theta", "R", "cycles", "resting", "q_rest",
        "held", "driven", "sigma", "_rng", "_draws", "_draw_i", "noise", "trace", "sigma_c",
        "_crng", "_cdraws", "_cdraw_i",
    )

    def __init__(
        self, params: ClockParams, *, rng: np.random.Generator | None = None,
        common: np.random.Generator | None = None, t0: float = 0.0,
    ) -> None:
        self.omega = params.omega
        self.mu = params.mu
        self.h = params.h
        self.c = params.mu / params.omega**2
        self.loss = 2.0 * params.mu / params.omega
        self.t = float(t0)
        self.cycles = 0
        self.resting = False
        self.q_rest = 0.0
        self.held = False
        self.driven = True
        self.sigma = params.noise / math.sqrt(2.0)
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._draws = np.empty(0)
        self._draw_i = 0
        self.sigma_c = params.noise_common
        self._crng = common if common is not None or self.sigma_c == 0.0 else common_rng(0)
        self._cdraws = np.empty(0)
        self._cdraw_i = 0
        self.noise = 0.0  # rotation still due at pi in this cycle (0: none or done)
        self.trace: list[tuple[float, float, float, float]] | None = None
        radius = params.amplitude if params.amplitude is not None else params.v_f
        theta = math.fmod(params.initial_phase, TWO_PI)
        if theta < 0.0:
            theta += TWO_PI
        # The radius after the kick shrinks by one friction loss per turning point passed.
        turnings = int(theta >= HALF_PI) + int(theta >= THREE_HALF_PI)
        self.theta = theta
        self.R = radius - turnings * self.loss
        if self.R <= 0.0:
            raise SimulationError("initial amplitude too small: the pendulum is at rest")
        if theta < PI and self.noisy:
            self.noise = self._rotation()
        elif self.sigma_c > 0.0:
            self._common_draw()  # cycle 0's common rotation is behind this start

    # -- noise --------------------------------------------------------------------------
    def _own(self) -> float:
        if self._draw_i >= len(self._draws):
            self._draws = self._rng.standard_normal(_NOISE_BLOCK)
            self._draw_i = 0
        z = float(self._draws[self._draw_i])
        self._draw_i += 1
        return z

    def _draw(self) -> float:
        z = self.sigma * self._own()
        if z == 0.0:
            z = 5e-324  # a zero draw would read as "already applied"
        return max(-NOISE_CAP, min(NOISE_CAP, z))

    @property
    def noisy(self) -> bool:
        return self.sigma > 0.0 or self.sigma_c > 0.0

    def _common_draw(self) -> float:
        if self._cdraw_i >= len(self._cdraws):
            assert self._crng is not None
            self._cdraws = self._crng.standard_normal(_NOISE_BLOCK)
            self._cdraw_i = 0
        z = float(self._cdraws[self._cdraw_i])
        self._cdraw_i += 1
        return z

    def _rotation(self) -> float:
        """This cycle's rotation at pi: the clock's own draw plus the wall's common one."""
        if self.sigma_c == 0.0:
            return self._draw()  # exactly the draw of a run without common noise
        z = self.sigma_c * self._common_draw()
        if self.sigma > 0.0:
            z = self.sigma * self._own() + z
        if z == 0.0:
            z = 5e-324
        return max(-NOISE_CAP, min(NOISE_CAP, z))

    # -- closed forms from the last event -------------------------------------------------
    def _turnings(self, theta0: float, theta1: float) -> int:
        """Turning points in (theta0, theta1], theta1 <= 2pi."""
        n = 0
        if theta0 < HALF_PI <= theta1:
            n = 1
        if theta0 < THREE_HALF_PI <= theta1:
            n += 1
        return n

    def _rest(self) -> tuple[float, float, float]:
        """(time, theta, radius before) where friction stops the swing in this cycle.

        The time is inf if the swing reaches the kick point.
        """
        R, theta = self.R, self.theta
        if theta < HALF_PI:
            if R <= self.loss:
                return self.t + (HALF_PI - theta) / self.omega, HALF_PI, R
            R -= self.loss
        if theta < THREE_HALF_PI and R <= self.loss:
            return self._time_of(THREE_HALF_PI), THREE_HALF_PI, R
        return INF, 0.0, 0.0

    def _time_of(self, b: float) -> float:
        """Time the phase reaches b (> theta, <= 2pi) in this cycle."""
        if self.noise != 0.0 and self.theta < PI:
            tp = self.t + (PI - self.theta) / self.omega
            if b <= PI:
                return self.t + (b - self.theta) / self.omega
            return tp + (b - (PI + self.noise)) / self.omega
        return self.t + (b - self.theta) / self.omega

    def _theta_at(self, t: float) -> tuple[float, bool]:
        """Phase at t within this cycle, and whether the noise rotation at pi was passed."""
        if self.noise != 0.0 and self.theta < PI:
            tp = self.t + (PI - self.theta) / self.omega
            if t >= tp:
                return PI + self.noise + self.omega * (t - tp), True
        return self.theta + self.omega * (t - self.t), False

    def next_kick_time(self) -> float:
        """Time of the next kick if no impulse arrives first (inf if there is none)."""
        if self.resting or not self.driven or self._rest()[0] < INF:
            return INF
        return self._time_of(TWO_PI)

    def _move(self, t: float) -> None:
        """Carry the state to time t within this cycle (t before the next kick or wrap)."""
        if t < self.t:
            raise SimulationError(f"cannot go back in time from {self.t!r} to {t!r}")
        if self.resting:
            self.t = t
            return
        rest, theta_r, R = self._rest()
        if t >= rest:
            sign = 1.0 if theta_r == HALF_PI else -1.0
            self.q_rest = sign * (R / self.omega - self.c)
            self.resting, self.R, self.theta, self.t = True, 0.0, theta_r, t
            self._log()
            return
        theta, passed = self._theta_at(t)
        if theta >= TWO_PI:
            t_wrap = self._time_of(TWO_PI)
            if t > t_wrap:
                raise SimulationError(f"moving to {t!r} would skip the kick at {t_wrap!r}")
            # Rounding may put theta on 2pi a hair early; the kick itself is taken by kick().
            theta = math.nextafter(TWO_PI, 0.0)
        if passed:
            self.noise = 0.0
        self.R -= self._turnings(self.theta, theta) * self.loss
        self.theta, self.t = theta, t

    def _to_kick_point(self, t: float) -> None:
        """Jump to the kick point at time t = _time_of(2pi), through this cycle's turnings."""
        self.R -= self._turnings(self.theta, TWO_PI) * self.loss
        self.t, self.theta, self.noise = t, TWO_PI, 0.0

    def advance(self, t: float) -> None:
        """Move to time t; an undriven pendulum swings on through its old kick point."""
        while not self.driven and not self.resting:
            wrap = self._time_of(TWO_PI)
            if wrap > t or self._rest()[0] <= t:
                break
            self._to_kick_point(wrap)
            self._wrap()
        self._move(t)

    def _wrap(self) -> None:
        self.theta = 0.0
        self.cycles += 1
        if self.noisy:
            self.noise = self._rotation()
        self._log()

    def kick(self) -> float:
        """Advance to the next kick and apply it; returns its time."""
        t = self.next_kick_time()
        if t == INF:
            raise SimulationError("this pendulum has no kick coming")
        self._to_kick_point(t)
        self.R = math.sqrt(self.R * self.R + self.h * self.h)
        self._wrap()
        return t

    # -- outside actions ------------------------------------------------------------------
    def impulse(self, t: float, dv: float) -> None:
        """At time t (>= now), change the velocity by dv: a knock through the wall."""
        if self.held:
            self.t = max(self.t, t)
            return
        self.advance(t)
        if self.theta == TWO_PI:
            raise SimulationError(f"impulse at {t!r} lands on a pending kick: kick first")
        if self.resting:
            self._set(self.q_rest, dv)
        else:
            x = self.R * math.sin(self.theta)
            y = self.R * math.cos(self.theta) + dv
            down = HALF_PI <= self.theta < THREE_HALF_PI
            if (y < 0.0) == down and y != 0.0:
                # Same direction, same centre: the knock only moves us on our circle.
                theta = math.atan2(x, y)
                self.theta = theta + TWO_PI if theta < 0.0 else theta
                self.R = math.hypot(x, y)
            else:
                centre = self.c if down else -self.c
                self._set(centre + x / self.omega, y)
        self._log()

    def _set(self, q: float, v: float) -> None:
        self.resting = False
        w = self.omega
        if v > 0.0:
            x = w * q + self.mu / w
            theta = math.atan2(x, v)
            self.theta = theta + TWO_PI if theta < 0.0 else theta
        elif v < 0.0:
            x = w * q - self.mu / w
            theta = math.atan2(x, v)
            self.theta = theta + TWO_PI if theta < 0.0 else theta
        elif abs(q) <= self.c:
            self.resting, self.q_rest, self.R = True, q, 0.0
            return
        elif q > 0.0:
            x, self.theta = w * q - self.mu / w, HALF_PI
        else:
            x, self.theta = w * q + self.mu / w, THREE_HALF_PI
        self.R = math.hypot(x, v)

    def hold(self) -> None:
        """A hand stops the pendulum where it is; it no longer moves, kicks or feels knocks."""
        q, _ = self.position_velocity()
        self.held = self.resting = True
        self.q_rest, self.R = q, 0.0
        self._log()

    def run_down(self) -> None:
        """The escapement stops driving (the weight is down): friction brings it to rest."""
        self.driven = False

    # -- observation (never changes the state) ------------------------------------------------
    def position_velocity(self) -> tuple[float, float]:
        if self.resting:
            return self.q_rest, 0.0
        return self.centre_of(self.theta) + self.R * math.sin(self.theta) / self.omega, (
            self.R * math.cos(self.theta)
        )

    def phase(self) -> float:
        """Unwrapped phase 2*pi*cycles + theta at the last event."""
        return TWO_PI * self.cycles + self.theta

    def phase_at(self, t: float) -> float:
        """Unwrapped phase at time t (>= the last event), assuming no impulse before t."""
        if t < self.t:
            raise SimulationError(f"phase_at({t!r}) is before the state's time {self.t!r}")
        if self.resting:
            return self.phase()
        rest = self._rest()[0]
        return TWO_PI * self.cycles + self._theta_at(min(t, rest))[0]

    def arcs_to(self, t: float) -> list[tuple[float, float, float, float, float, float]]:
        """The motion from the last event to time t as arcs (t0, t1, centre, q0, v0, omega).

        On [t0, t1) the pendulum is q = centre + (q0 - centre) cos(w s) + (v0/w) sin(w s),
        s = t - t0.  Boundaries are cut with the same closed forms as the events, so the
        arcs are the exact motion, not a sampling of it.  Does not change the state.
        """
        w = self.omega
        arcs: list[tuple[float, float, float, float, float, float]] = []
        if self.resting:
            if t > self.t:
                arcs.append((self.t, t, self.q_rest, self.q_rest, 0.0, w))
            return arcs
        tc, theta, R, noise = self.t, self.theta, self.R, self.noise
        while tc < t:
            b = _next_boundary(theta, noise)
            # The same closed form as _time_of: after the rotation at pi, from pi + noise.
            tb = tc + (b - theta) / w
            if b == TWO_PI and self.driven:
                tb = max(tb, t)  # a driven swing ends at its kick, however t was rounded
            centre = self.centre_of(theta)
            arcs.append((tc, min(tb, t), centre, centre + R * math.sin(theta) / w,
                         R * math.cos(theta), w))
            if tb >= t:
                break
            tc = tb
            if b == PI:
                theta, noise = PI + noise, 0.0
            elif b == TWO_PI:
                theta = 0.0  # only an undriven pendulum swings through its kick point
            else:
                theta = b
                if R <= self.loss:
                    sign = 1.0 if b == HALF_PI else -1.0
                    q = sign * (R / w - self.c)
                    arcs.append((tc, t, q, q, 0.0, w))
                    break
                R -= self.loss
        return arcs

    def centre_of(self, theta: float) -> float:
        return -self.c if (theta < HALF_PI or theta >= THREE_HALF_PI) else self.c

    def _log(self) -> None:
        if self.trace is not None:
            self.trace.append((self.t, self.theta, self.R, self.noise))

    def start_trace(self) -> None:
        """Record (t, theta, R, noise due) after every event, for the clock's motion."""
        self.trace = []
        self._log()


def _next_boundary(theta: float, noise: float) -> float:
    if theta < HALF_PI:
        return HALF_PI
    if theta < PI and noise != 0.0:
        return PI
    if theta < THREE_HALF_PI:
        return THREE_HALF_PI
    return TWO_PI


def clock_rng(seed: int, index: int) -> np.random.Generator:
    """The noise stream of clock `index` (0-based) for a run seed: the same in every process."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def common_rng(seed: int) -> np.random.Generator:
    """The wall's common noise stream for a run seed: every clock draws the same one."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), COMMON_TAG]))
