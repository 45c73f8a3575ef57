"""A clock's motion as exact arcs, and where it crosses a photogate's beam."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import cast

Arc = tuple[float, float, float, float, float, float]  # t0, t1, centre, q0, v0, omega
ARC_FIELDS = 6


def state_on(arc: Arc, t: float) -> tuple[float, float]:
    """(q, v) at time t on the arc."""
    t0, _, c, q0, v0, w = arc
    s = w * (t - t0)
    return c + (q0 - c) * math.cos(s) + v0 / w * math.sin(s), -(q0 - c) * w * math.sin(s) + (
        v0 * math.cos(s)
    )


def rising_crossings(arcs: Iterable[Arc], gate: float) -> list[float]:
    """Times the pendulum passes q = gate moving towards +q.

    On a rising arc q - centre = (R/w) sin(theta), theta in [-pi/2, pi/2] increasing at w,
    so the crossing is the single theta_g = asin(w (gate - centre) / R) if the arc reaches it.
    """
    out = []
    for t0, t1, c, q0, v0, w in arcs:
        # A rising arc turns about the lower centre; from the lower turning point its v0 is
        # R*cos(3pi/2), a rounding hair below zero, not a falling arc.
        if t1 <= t0 or c > 0.0 or (c == 0.0 and v0 < 0.0):
            continue
        v0 = max(v0, 0.0)
        x0 = w * (q0 - c)
        R = math.hypot(x0, v0)
        if R == 0.0:
            continue
        s = w * (gate - c) / R
        if not -1.0 < s < 1.0:
            continue
        theta0 = math.atan2(x0, v0)
        theta_g = math.asin(s)
        if theta_g < theta0:
            continue
        t = t0 + (theta_g - theta0) / w
        if t < t1:
            out.append(t)
    return out


def flatten(arcs: Sequence[Arc]) -> list[float]:
    return [x for arc in arcs for x in arc]


def unflatten(data: Sequence[float]) -> list[Arc]:
    if len(data) % ARC_FIELDS:
        raise ValueError(f"motion data has {len(data)} numbers, not a multiple of {ARC_FIELDS}")
    # Whole arcs only (checked above): each slice is exactly the six fields of an Arc.
    arcs = [tuple(data[i : i + ARC_FIELDS]) for i in range(0, len(data), ARC_FIELDS)]
    return cast("list[Arc]", arcs)
