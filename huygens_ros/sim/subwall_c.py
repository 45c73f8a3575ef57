"""The sub-wall stepped in C: :class:`~huygens_ros.sim.subwall.SubWall`, bit for bit.

The kernel (``_kernel.c``, hk_sub_*) holds every clock's pendulum, knocks on their way
and the lockstep state its kicks, motion and statuses are drawn from, and repeats
SubWall's and ClockProcess's operations in their order.  Python keeps what is not the
event loop: validation and the start (by building the SubWall), the noise streams (each
pendulum's own generators, handed over a block at a time exactly as the pendulum draws
them) and the messages' objects.  While the kernel steps, the clocks' processes stand
still; they are set to the kernel's state when the run is over, or when the kernel hands
an event back (Python then takes that step on and keeps the rest of the run: a
SimulationError is then raised, word for word, by Python; so are sim times past 8e9 s).

:func:`sub_wall` gives the compiled one when the kernel is built and the clocks are as a
host of every clock makes them (see :func:`~huygens_ros.sim.subwall_state.unsupported`).
"""

from __future__ import annotations

import ctypes
import weakref
from collections.abc import Sequence
from typing import cast

import numpy as np

from huygens_ros.errors import ParameterError
from huygens_ros.sim import fast
from huygens_ros.sim.lockstep import ClockProcess, ClockState, Kick, Status
from huygens_ros.sim.pendulum import _NOISE_BLOCK
from huygens_ros.sim.subwall import Sent, SubWall
from huygens_ros.sim.subwall_state import (
    STATES,
    Arrays,
    apply,
    arcs_of,
    arrays_of,
    constants,
    unsupported,
)

_OK, _NOISE, _NOMEM = 0, 3, -2
_DONE = int(ClockState.DONE)
_ST = 9  # the kernel's SW_ST: a step's status row (due, status, state)


def _bind(lib: ctypes.CDLL | None) -> ctypes.CDLL | None:
    if lib is None:
        return None
    p, i64, d, c_int = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double, ctypes.c_int
    try:
        lib.hk_sub_new.argtypes = [c_int, p, p, p, p, i64, d]
        lib.hk_sub_new.restype = p
        lib.hk_sub_free.argtypes = [p]
        lib.hk_sub_free.restype = None
        lib.hk_sub_draws.argtypes = [p, c_int, c_int, p, i64, i64]
        lib.hk_sub_draws.restype = None
        lib.hk_sub_set.argtypes = [p] * 10
        lib.hk_sub_set.restype = c_int
        lib.hk_sub_sizes.argtypes = [p, p, p]
        lib.hk_sub_sizes.restype = None
        lib.hk_sub_get.argtypes = [p] * 8
        lib.hk_sub_get.restype = None
        lib.hk_sub_step.argtypes = [p, d, i64, c_int, c_int, p, p, p]
        lib.hk_sub_step.restype = c_int
        lib.hk_sub_out.argtypes = [p, p, p]
        lib.hk_sub_out.restype = None
        lib.hk_sub_next.argtypes = [p]
        lib.hk_sub_next.restype = d
    except AttributeError:
        return None
    return lib


_LIB = _bind(fast._LIB)
KERNEL_AVAILABLE = _LIB is not None


def sub_wall(procs: Sequence[ClockProcess]) -> SubWall | CompiledSubWall:
    """The clocks as one sub-wall: compiled if the kernel is built and can step them."""
    wall = SubWall(procs)
    if _LIB is None or unsupported(wall.procs) is not None:
        return wall
    return CompiledSubWall(wall)


class CompiledSubWall:
    """SubWall's step, done, blocked_at, by the kernel; `python` is the SubWall itself."""

    def __init__(self, wall: SubWall) -> None:
        assert _LIB is not None
        why = unsupported(wall.procs)
        if why is not None:
            raise ParameterError("compiled sub-wall", why, "clocks as a host of all makes them")
        self.python = wall
        self.procs = wall.procs
        self.n = n = wall.n
        self._lib = _LIB
        cd, ci, alpha, delay = constants(self.procs)
        first = self.procs[0]
        handle = _LIB.hk_sub_new(n, cd.ctypes.data, ci.ctypes.data, alpha.ctypes.data,
                                 delay.ctypes.data, first.periods, first.reference_period)
        if not handle:
            raise MemoryError("no memory for the compiled sub-wall")
        self._h: int | None = handle
        self._free = weakref.finalize(self, _LIB.hk_sub_free, handle)
        self._draws: list[list[np.ndarray | None]] = [[None, None] for _ in range(n)]
        for i, p in enumerate(self.procs):
            q = p.pendulum
            if q.sigma > 0.0:
                self._hand_draws(i, 1, q._draws, q._draw_i)
            if q.sigma_c > 0.0:
                self._hand_draws(i, 2, q._cdraws, q._cdraw_i)
        a = arrays_of(self.procs)
        if _LIB.hk_sub_set(handle, *_pointers(a)) != _OK:
            raise MemoryError("no memory for the compiled sub-wall")
        self._st = np.zeros((n, _ST), dtype=np.int64)
        self._seen = np.zeros(n, dtype=np.int64)
        self._info = np.zeros(3, dtype=np.int64)
        self._args = (self._st.ctypes.data, self._seen.ctypes.data, self._info.ctypes.data)
        self._ptr = (ctypes.c_void_p * 5)()
        self._count = (ctypes.c_int64 * 3)()

    @property
    def compiled(self) -> bool:
        """Whether the kernel still steps the clocks (not once it has handed them back)."""
        return self._h is not None

    @property
    def done(self) -> bool:
        # The kernel hands the clocks back once all are done.
        return self._h is None and self.python.done

    def blocked_at(self) -> float:
        if self._h is None:
            return self.python.blocked_at()
        return float(self._lib.hk_sub_next(self._h))

    def step(self, *, horizon: float, kicks: int, quiet: bool = False) -> list[Sent]:
        """SubWall.step."""
        if self._h is None:
            return self.python.step(horizon=horizon, kicks=kicks, quiet=quiet)
        lib, h, info = self._lib, self._h, self._info
        fresh = 1
        while True:
            rc = lib.hk_sub_step(h, horizon, kicks, int(quiet), fresh, *self._args)
            if rc != _NOISE:
                break
            self._more_draws(int(info[0]), int(info[1]), int(info[2]))
            fresh = 0
        if rc == _NOMEM:
            raise MemoryError("no memory for the compiled sub-wall's step")
        out = self._sent()
        if rc != _OK:
            # An event Python must take (its error, or a stamp past int64): it goes on.
            self._hand_back()
            taken = sum(len(s.kicks) for s in out)
            self.python.take_events(out, horizon=horizon, kicks=kicks - taken)
            self.python.statuses(out, quiet=quiet)
            return out
        if self._statuses(out):
            self._hand_back()
        return out

    # -- the kernel's outputs --------------------------------------------------------------
    def _sent(self) -> list[Sent]:
        """What the step sent, clock by clock (statuses apart)."""
        assert self._h is not None
        self._lib.hk_sub_out(self._h, self._ptr, self._count)
        n_kicks, n_msgs, n_arcs = self._count
        ptr = self._ptr
        out = [Sent(moved=bool(m)) for m in _ints(ptr[4], self.n)]
        if n_kicks:
            times = _floats(ptr[0], n_kicks)
            k = _ints(ptr[1], 3 * n_kicks)
            for m, t in enumerate(times):
                out[k[3 * m]].kicks.append(Kick(k[3 * m + 1], t, bool(k[3 * m + 2])))
        if n_msgs:
            msgs = _ints(ptr[2], 2 * n_msgs)
            arcs = arcs_of(_floats(ptr[3], 6 * n_arcs))
            at = 0
            for m in range(0, 2 * n_msgs, 2):
                count = msgs[m + 1]
                out[msgs[m]].motion.append(arcs[at:at + count])
                at += count
        return out

    def _statuses(self, out: list[Sent]) -> bool:
        """The step's statuses into `out`; whether every clock is done."""
        seen = tuple(self._seen.tolist())
        done = True
        for i, (row, sent) in enumerate(zip(self._st.tolist(), out, strict=True)):
            if row[0]:
                sent.status = Status(i, row[1], row[2], STATES[row[3]], row[4], row[5],
                                     row[6], seen, row[7])
            done = done and row[8] == _DONE
        return done

    # -- noise and the hand-back -----------------------------------------------------------
    def _hand_draws(self, i: int, which: int, draws: np.ndarray, at: int) -> None:
        arr = np.ascontiguousarray(draws, dtype=float)
        self._draws[i][which - 1] = arr  # the kernel reads it in place
        self._lib.hk_sub_draws(self._h, i, which, arr.ctypes.data, len(arr), at)

    def _more_draws(self, i: int, which: int, at: int) -> None:
        """A stream that ran out during an event: the draws from where that event began,
        then the next block of the pendulum's generator (drawn as the pendulum would)."""
        q = self.procs[i].pendulum
        rng = q._rng if which == 1 else q._crng
        old = self._draws[i][which - 1]
        assert rng is not None and old is not None
        self._hand_draws(i, which, np.concatenate([old[at:], rng.standard_normal(_NOISE_BLOCK)]),
                         0)

    def _arrays(self) -> Arrays:
        assert self._h is not None
        heap_n = np.zeros(self.n, dtype=np.int64)
        acc_n = np.zeros(self.n, dtype=np.int64)
        self._lib.hk_sub_sizes(self._h, heap_n.ctypes.data, acc_n.ctypes.data)
        a = Arrays.empty(self.n, heap_n, acc_n)
        self._lib.hk_sub_get(self._h, *_pointers(a)[:5], a.heaps.ctypes.data,
                             a.arcs.ctypes.data)
        return a

    def _hand_back(self) -> None:
        """The clocks' processes take the kernel's state; Python steps them from now on."""
        apply(self._arrays(), self.procs)
        for p, (own, common) in zip(self.procs, self._draws, strict=True):
            # The streams as the kernel read them (apply set the indices into them).
            if own is not None:
                p.pendulum._draws = own
            if common is not None:
                p.pendulum._cdraws = common
        self.python.requeue_all()
        self._free()
        self._h = None


def _pointers(a: Arrays) -> list[int]:
    """hk_sub_set's arrays, in its order."""
    return [a.pd.ctypes.data, a.pi.ctypes.data, a.recent.ctypes.data, a.hs.ctypes.data,
            a.hs_seen.ctypes.data, a.heap_n.ctypes.data, a.heaps.ctypes.data,
            a.acc_n.ctypes.data, a.arcs.ctypes.data]


# The kernel's arrays, copied out (it reuses them at the next step).
def _floats(ptr: int | None, count: int) -> list[float]:
    return cast("list[float]", memoryview(ctypes.string_at(ptr or 0, 8 * count)).cast("d")
                .tolist())


def _ints(ptr: int | None, count: int) -> list[int]:
    return memoryview(ctypes.string_at(ptr or 0, 8 * count)).cast("q").tolist()
