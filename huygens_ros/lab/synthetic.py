"""Lab-like logs made by the twin: its photogate crossings with seeded acquisition defects.

The crossings come from a bag the rig recorded (``/photogate/crossings``, which already
carry the board's timing noise); :func:`damage` then does what a real acquisition does:

* a board stall: every clock loses the crossings of ``stall`` periods from ``stall_at``;
* a clock stopped by hand: ``stop_clock``'s crossings end after its period ``stop_at``;
* missed crossings: each other crossing is lost with probability ``drop``;
* bounces: each crossing kept is seen again ``bounce_s`` later with probability ``bounce``.

The first ``keep_first`` crossings of each clock are never touched, so that cycle 0 is the
same crossing before and after.  Everything is drawn from one ``random.Random(seed)``.
:class:`Damage` keeps the truth: each surviving crossing's cycle number and what was done.

``python -m huygens_ros.lab.synthetic --bag B --out F.csv --seed S`` writes such a log as
CSV (examples/lab_recording.csv is made this way; its header says how).
"""

from __future__ import annotations

import argparse
import json
import random
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from huygens_ros.bag.reader import open_bag
from huygens_ros.errors import HuygensError
from huygens_ros.ros import cdr
from huygens_ros.ros.topics import CROSSINGS


def twin_crossings(bag: str | Path) -> dict[int, list[int]]:
    """Clock number -> its crossing stamps (ns) in a bag the rig recorded."""
    out: dict[int, list[int]] = {}
    for _, _, _, raw in open_bag(bag).messages([CROSSINGS]):
        name, stamp = cdr.parse_header(raw)
        out.setdefault(int(name.removeprefix("clock_")), []).append(stamp)
    return {k: sorted(v) for k, v in sorted(out.items())}


@dataclass
class Damage:
    """A damaged log and its truth, per clock number."""

    times: dict[int, list[float]] = field(default_factory=dict)  # what the log holds, sorted
    cycles: dict[int, list[int]] = field(default_factory=dict)  # cycle of each true crossing
    true_times: dict[int, list[float]] = field(default_factory=dict)
    bounces: dict[int, int] = field(default_factory=dict)
    dropped: dict[int, int] = field(default_factory=dict)
    stalled: dict[int, int] = field(default_factory=dict)
    stopped_after: dict[int, float] = field(default_factory=dict)

    def missing(self, clock: int) -> int:
        """Cycles with no crossing between the clock's first and last surviving one."""
        c = self.cycles[clock]
        return c[-1] - c[0] + 1 - len(c)

    def gap_sizes(self, clock: int) -> list[tuple[int, int]]:
        """(cycle before the gap, cycles missing) of every gap, in order."""
        c = self.cycles[clock]
        return [(a, b - a - 1) for a, b in zip(c, c[1:], strict=False) if b - a > 1]


def damage(
    times: dict[int, list[float]],
    *,
    seed: int,
    drop: float = 0.015,
    bounce: float = 0.01,
    bounce_s: float = 0.005,
    stall_at: int | None = 600,
    stall: int = 30,
    stop_clock: int | None = 2,
    stop_at: int = 1500,
    keep_first: int = 5,
) -> Damage:
    rng = random.Random(seed)
    out = Damage()
    if stall_at is not None:
        ref = times[min(times)]
        period = (ref[-1] - ref[0]) / (len(ref) - 1)
        gap = (ref[stall_at] + 0.5 * period, ref[stall_at] + (stall + 0.5) * period)
    for k, ts in sorted(times.items()):
        kept: list[tuple[int, float]] = []
        out.dropped[k] = out.stalled[k] = out.bounces[k] = 0
        for i, t in enumerate(ts):
            if k == stop_clock and i > stop_at:
                break
            if i >= keep_first and stall_at is not None and gap[0] < t < gap[1]:
                out.stalled[k] += 1
                continue
            if i >= keep_first and rng.random() < drop:
                out.dropped[k] += 1
                continue
            kept.append((i, t))
        if k == stop_clock:
            out.stopped_after[k] = kept[-1][1]
        log = []
        for _, t in kept:
            log.append(t)
            if rng.random() < bounce:
                log.append(t + bounce_s)
                out.bounces[k] += 1
        out.times[k] = sorted(log)
        out.cycles[k] = [i for i, _ in kept]
        out.true_times[k] = [t for _, t in kept]
    return out


def csv_text(times: dict[int, list[float]], *, header: Sequence[str] = (), digits: int = 9,
             interleave: bool = True) -> str:
    """The log as CSV: rows in time order across clocks, or clock after clock."""
    rows = [(t, k) for k, ts in times.items() for t in ts]
    if interleave:
        rows.sort()
    lines = [f"# {h}" for h in header] + ["time,clock"]
    lines += [f"{t:.{digits}f},clock_{k}" for t, k in rows]
    return "\n".join(lines) + "\n"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m huygens_ros.lab.synthetic",
                                 description="Write a twin-made lab log with seeded defects.")
    ap.add_argument("--bag", type=Path, required=True, help="a bag the rig recorded")
    ap.add_argument("--out", type=Path, required=True, help="CSV file to write")
    ap.add_argument("--seed", type=int, default=7)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        bag = open_bag(args.bag)
        stamps = twin_crossings(args.bag)
    except HuygensError as exc:
        print(f"synthetic: error: {exc}", file=sys.stderr)
        return 1
    meta = bag.metadata
    times = {k: [s / 1e9 for s in v] for k, v in stamps.items()}
    d = damage(times, seed=args.seed)
    gate = meta.get("config", {}).get("photogate", {})
    header = [
        f"made by huygens_ros twin: config {meta.get('config_file')}, seed "
        f"{gate.get('seed')}, {meta.get('periods')} periods, gate noise "
        f"{gate.get('timing_uncertainty')} s (the crossings of {args.bag})",
        f"defects injected by huygens_ros.lab.synthetic.damage, seed {args.seed}: stall of 30 "
        "periods at period 600, clock_2 stopped after period 1500,",
        f"  missed crossings {json.dumps(d.dropped)}, bounces at +5 ms {json.dumps(d.bounces)}",
        "times in seconds from the start, written to the microsecond",
    ]
    args.out.write_text(csv_text(d.times, header=header, digits=6))
    return 0


if __name__ == "__main__":
    sys.exit(main())
