"""A whole lockstep wall in one process: N ClockProcesses passing their messages by hand.

A test harness, not part of the rig: it scrambles which clock steps next, and the
impacts must still come out identical to the whole-run core's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from huygens_ros.sim.lockstep import ClockProcess, Status, check_delays
from huygens_ros.sim.params import PAPER_OMEGA, ClockParams, WallParams


def delayed_trio(rng: np.random.Generator) -> tuple[list[ClockParams], WallParams, int, int]:
    """Clock 3 by clock 1, clock 2 far away, noisy and slightly detuned: a knock from 3
    reaches 1 long before any word of it reaches 2.  (clocks, wall, periods, seed)."""
    clocks = [ClockParams(omega=PAPER_OMEGA * (1 + rng.uniform(-0.01, 0.01)),
                          initial_phase=rng.uniform(0, 2 * np.pi), noise=0.3)
              for _ in range(3)]
    wall = WallParams.from_positions([0.0, 600.0, 1.0], float(rng.uniform(0.01, 0.05)))
    return clocks, wall, int(rng.integers(5, 40)), int(rng.integers(0, 1000))


def run_in_process(
    clocks: Sequence[ClockParams],
    alpha: Sequence[Sequence[float]],
    delay: Sequence[Sequence[float]],
    *,
    seed: int = 0,
    periods: int,
    order: Sequence[int] | None = None,
    implicit: bool = True,
    counts: dict[str, int] | None = None,
    processes: list[ClockProcess] | None = None,
) -> list[list[int]]:
    """Drive N ClockProcesses by passing their messages around in one process.

    For tests: the message order is scrambled by `order` (which clock gets to step
    next), yet the impacts must come out identical to the whole-run core's.
    Returns each clock's impact stamps; `counts` (if given) gets the messages sent,
    `processes` (if given) the clocks' processes as they ended.
    A clock is stepped with quiet=True only after a whole round in which nothing moved,
    as a node is after its quiet time.
    """
    n = len(clocks)
    check_delays(delay)
    procs = [
        ClockProcess(i, n, clocks[i], alpha=alpha[i], delay=[delay[i][j] for j in range(n)],
                     seed=seed, periods=periods, reference_period=clocks[0].period,
                     motion=False, wall_delay=delay if implicit else None)
        for i in range(n)
    ]
    if processes is not None:
        processes.extend(procs)
    stamps: list[list[int]] = [[] for _ in range(n)]
    # What each clock has yet to hear: (sender, stamp) impacts and statuses, in order.
    inbox: list[list[tuple[int, int] | Status]] = [[] for _ in range(n)]
    for p in procs:
        st = p.make_status()
        for q in procs:
            q.on_status(st)
    schedule = [*(order or ()), *range(n)]
    idle = 0
    step = 0
    tally = counts if counts is not None else {}
    tally.setdefault("impacts", 0)
    tally.setdefault("statuses", 0)
    while not all(p.done for p in procs):
        i = schedule[step % len(schedule)]
        step += 1
        p = procs[i]
        for msg in inbox[i]:
            if isinstance(msg, Status):
                p.on_status(msg)
            else:
                p.on_impact(*msg)
        inbox[i].clear()
        kicks, _, status = p.step(quiet=idle >= len(schedule))
        tally["impacts"] += len(kicks)
        tally["statuses"] += status is not None
        for k in kicks:
            stamps[i].append(k.stamp)
            for j in range(n):
                if j != i:
                    inbox[j].append((i, k.stamp))
        if status is not None:
            for j in range(n):
                if j != i:
                    inbox[j].append(status)
        idle = 0 if (kicks or status) else idle + 1
        if idle > 2 * len(schedule) and not any(inbox):
            raise RuntimeError("lockstep deadlock")  # a protocol bug, never a user error
    return stamps

