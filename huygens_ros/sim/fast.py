"""Whole runs in C: :func:`simulate` is :func:`huygens_ros.sim.wall.simulate`, bit for bit.

The kernel (``_kernel.c``, loaded with ctypes) repeats the reference's floating-point
operations in the same order.  Python keeps everything that is not the event loop:
validation and the initial state (by building a :class:`~huygens_ros.sim.wall.Wall`), the
noise streams (the same numpy generators, drawn ahead) and the :class:`Run` it returns.
Without a built kernel, :func:`simulate` is the reference itself.
"""

from __future__ import annotations

import ctypes
import gc
import glob
import math
import os
import sys
from collections.abc import Sequence

import numpy as np

from huygens_ros.errors import ParameterError
from huygens_ros.sim import wall as _wall
from huygens_ros.sim.params import ClockParams, WallParams
from huygens_ros.sim.pendulum import _NOISE_BLOCK, INF, Pendulum, clock_rng, common_rng

_ABI = 5
_OK, _FULL_IMPACTS, _FULL_PHASE, _NOISE, _SIM_ERROR, _TOO_LONG = 0, 1, 2, 3, -1, -3
# Past ~9.2e9 s a stamp in ns leaves int64 (the kernel checks): such runs, and any too big
# to hold in memory anyway, are left to Python's big integers.
_MAX_TIME = 1.0e8
_SLACK = 1.05  # coupling and stops change kick counts by far less than 5 %
_GROWTH = 16  # a run that needs 16 times the kicks expected is left to the reference


def _load() -> ctypes.CDLL | None:
    here = os.path.dirname(os.path.abspath(__file__))
    for path in sorted(glob.glob(os.path.join(here, "_kernel*.so"))):
        try:
            lib = ctypes.CDLL(path)
            if lib.hk_abi() != _ABI:
                continue  # a stale build of an older kernel
            fn = lib.hk_run
        except (OSError, AttributeError):
            continue
        p, i64, d = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double
        # hk_run's signature: n; dpar, ipar, alpha, delay, draws, draw_off, draw_len,
        # cdraws, cdraw_off, cdraw_len; periods, until, period0; imp_cap, kick_t,
        # imp_stamp, imp_clock; phase_cap, phase, counts, stopped, end_out, final.
        fn.argtypes = [ctypes.c_int, *[p] * 10, i64, d, d, i64, p, p, p, i64, *[p] * 5]
        fn.restype = ctypes.c_int
        lib.hk_math.argtypes = [i64, p, p, p, p, p]
        lib.hk_math.restype = None
        lib.hk_constants.argtypes = [p]
        lib.hk_constants.restype = None
        # math.hypot's algorithm changed in 3.12 (fma squares): copy this interpreter's.
        lib.hk_set_hypot(int(sys.version_info >= (3, 12)))
        return lib
    return None


_LIB = _load()
KERNEL_AVAILABLE = _LIB is not None


def _check_run(periods: int | None, until: float | None) -> None:
    """Wall.run's own checks, in its order."""
    if periods is None and until is None:
        raise ParameterError("periods", None, "given (or 'until')")
    if periods is not None and (int(periods) != periods or periods < 1):
        raise ParameterError("periods", periods, "an integer >= 1")
    if until is not None and not (until > 0.0 and math.isfinite(until)):
        raise ParameterError("until", until, "a finite time > 0 s")


class _Noise:
    """One normal stream (a clock's own, or its copy of the common one) past the draws its
    Pendulum already made."""

    def __init__(self, rng: np.random.Generator, used: int, need: int) -> None:
        self.rng = rng
        self.used = used
        self.draws = np.empty(0)
        self.extend(need)

    def extend(self, need: int) -> None:
        # Whole blocks, as Pendulum._draw takes them: the stream is the same either way.
        blocks = -(-(self.used + need - len(self.draws)) // _NOISE_BLOCK)
        if blocks > 0:
            more = self.rng.standard_normal(blocks * _NOISE_BLOCK)
            self.draws = np.concatenate([self.draws, more])

    @property
    def available(self) -> int:
        return len(self.draws) - self.used


def simulate(
    clocks: Sequence[ClockParams],
    wall: WallParams,
    *,
    periods: int | None = None,
    until: float | None = None,
    seed: int = 0,
) -> _wall.Run:
    """:func:`huygens_ros.sim.wall.simulate`, with the event loop in C when the kernel is built."""
    if _LIB is None:
        return _wall.simulate(clocks, wall, periods=periods, until=until, seed=seed)
    w = _wall.Wall(clocks, wall, seed=seed)  # the reference's validation and initial state
    _check_run(periods, until)
    _, run = _kernel_run(w, seed, periods, until)
    # Otherwise the reference raises its SimulationError (or, were C wrong, gives the answer).
    return run if run is not None else w.run(periods=periods, until=until)


def _kernel_run(
    w: _wall.Wall,
    seed: int,
    periods: int | None,
    until: float | None,
    final: np.ndarray | None = None,
) -> tuple[int, _wall.Run | None]:
    """Run the untouched Wall `w` in C: (status, Run), the Run None unless status is 0.

    `final`, an (n, 9) float array, receives each clock's end state (t, theta, R, q_rest,
    noise, cycles, resting, held, driven): the tests compare what a Run does not show.
    """
    span = _span(w, periods, until)
    if span > _MAX_TIME:
        return _TOO_LONG, None
    inputs = _Inputs(w, periods, until)
    # Kicks expected in the span; a stopped clock kicks less, an undriven one wraps instead.
    expect = [int(span * p.omega / (2.0 * math.pi)) + 64 for p in w.pendulums]
    noise = _noise_streams(w.pendulums, seed, expect)
    common = _common_streams(w.pendulums, seed, expect)
    imp_cap = sum(expect)
    phase_cap = expect[0] if periods is None else min(int(periods), expect[0])
    imp_max, phase_max = _GROWTH * imp_cap, _GROWTH * phase_cap
    while True:
        out = _Outputs(inputs.n, imp_cap, phase_cap)
        rc = _call(inputs, _Draws(noise), _Draws(common), out, final)
        if rc == _OK:
            return rc, out.run(until)
        if rc == _NOISE:
            short = int(out.counts[2])
            z = noise[short] if short < inputs.n else common[short - inputs.n]
            assert z is not None
            z.extend(2 * z.available)
        elif rc == _FULL_IMPACTS and imp_cap < imp_max:
            imp_cap *= 2
        elif rc == _FULL_PHASE and phase_cap < phase_max:
            phase_cap *= 2
        else:
            # A SimulationError, or far more kicks than the span holds: Wall.run's
            # `periods` end never comes if clock 0 rests by friction while others run.
            return rc, None


def _span(w: _wall.Wall, periods: int | None, until: float | None) -> float:
    """The sim time (s) the run may last, at most."""
    return min(
        INF if until is None else until,
        INF if periods is None else periods * w.params[0].period * _SLACK,
    )


def _noise_streams(pend: Sequence[Pendulum], seed: int,
                   expect: Sequence[int]) -> list[_Noise | None]:
    return [
        # A Pendulum with noise and theta < pi drew its first value in __init__.
        _Noise(clock_rng(seed, i), int(p.theta < math.pi), expect[i]) if p.sigma > 0.0
        else None
        for i, p in enumerate(pend)
    ]


def _common_streams(pend: Sequence[Pendulum], seed: int,
                    expect: Sequence[int]) -> list[_Noise | None]:
    # Every Pendulum with common noise took cycle 0's draw in __init__, applied or not.
    return [_Noise(common_rng(seed), 1, expect[i]) if p.sigma_c > 0.0 else None
            for i, p in enumerate(pend)]


class _Inputs:
    """The wall's parameters and state as the kernel's arrays (what one attempt reads)."""

    def __init__(self, w: _wall.Wall, periods: int | None, until: float | None) -> None:
        clocks, pend = w.params, w.pendulums
        self.n = len(pend)
        self.dpar = np.array(
            [
                [p.omega, p.mu, p.h, p.c, p.loss, p.sigma, p.t, p.theta, p.R, p.q_rest, p.noise,
                 p.sigma_c]
                for p in pend
            ]
        )
        self.ipar = np.array(
            [
                [
                    p.cycles,
                    p.resting,
                    p.held,
                    p.driven,
                    int(c.stop_at_period),
                    int(c.stop_mode == "run_down"),
                ]
                for p, c in zip(pend, clocks, strict=True)
            ],
            dtype=np.int64,
        )
        self.alpha = np.ascontiguousarray(w.wall.alpha, dtype=float)
        self.delay = np.ascontiguousarray(w.wall.delay, dtype=float)
        self.periods = 0 if periods is None else int(periods)
        self.until = INF if until is None else float(until)
        self.reference_period = clocks[0].period


class _Draws:
    """Every clock's unused noise draws, end to end, with each clock's offset and length."""

    def __init__(self, noise: Sequence[_Noise | None]) -> None:
        streams = [np.empty(0) if z is None else z.draws[z.used :] for z in noise]
        self.values = np.concatenate(streams)
        self.length = np.array([len(s) for s in streams], dtype=np.int64)
        self.offset = np.concatenate([[0], np.cumsum(self.length)[:-1]]).astype(np.int64)


class _Outputs:
    """The arrays one attempt of the kernel fills, sized by its capacities."""

    def __init__(self, n: int, imp_cap: int, phase_cap: int) -> None:
        self.n = n
        self.imp_cap = imp_cap
        self.phase_cap = phase_cap
        self.kick_t = np.empty(imp_cap)
        self.stamps = np.empty(imp_cap, dtype=np.int64)
        self.who = np.empty(imp_cap, dtype=np.int32)
        self.phase = np.empty(phase_cap * n)
        self.counts = np.zeros(3, dtype=np.int64)  # impacts, phase rows, noise-short clock
        self.stopped = np.empty(n)
        self.end = np.empty(1)

    def run(self, until: float | None) -> _wall.Run:
        """The Run of a finished attempt, as Wall.run builds it."""
        n = self.n
        m, rows = int(self.counts[0]), int(self.counts[1])
        who, kick_t, end_time = self.who[:m], self.kick_t[:m], float(self.end[0])
        return _wall.Run(
            kicks=[kick_t[who == i] for i in range(n)],
            impacts=_impact_tuples(self.stamps[:m], who),
            phase=self.phase[: rows * n].reshape(rows, n).copy(),
            # Wall.run keeps the `until` object itself unless a kick ended the run earlier.
            end_time=until if until is not None and end_time == until else end_time,
            stopped=self.stopped.tolist(),
        )


def _call(inp: _Inputs, draws: _Draws, common: _Draws, out: _Outputs,
          final: np.ndarray | None) -> int:
    """One hk_run over the arrays, in the order of its C signature."""
    assert _LIB is not None
    return int(_LIB.hk_run(
        inp.n,
        inp.dpar.ctypes.data,
        inp.ipar.ctypes.data,
        inp.alpha.ctypes.data,
        inp.delay.ctypes.data,
        draws.values.ctypes.data,
        draws.offset.ctypes.data,
        draws.length.ctypes.data,
        common.values.ctypes.data,
        common.offset.ctypes.data,
        common.length.ctypes.data,
        inp.periods,
        inp.until,
        inp.reference_period,
        out.imp_cap,
        out.kick_t.ctypes.data,
        out.stamps.ctypes.data,
        out.who.ctypes.data,
        out.phase_cap,
        out.phase.ctypes.data,
        out.counts.ctypes.data,
        out.stopped.ctypes.data,
        out.end.ctypes.data,
        None if final is None else final.ctypes.data,
    ))


def _impact_tuples(stamps: np.ndarray, who: np.ndarray) -> list[tuple[int, int]]:
    # A run's impacts are ~1e5 tuples: the cyclic GC would walk them all several times
    # over while they are made, and no cycle can form among ints in tuples.
    gc_was_on = gc.isenabled()
    gc.disable()
    try:
        return list(zip(stamps.tolist(), who.tolist(), strict=True))
    finally:
        if gc_was_on:
            gc.enable()
