"""The paper's free-decay step: mu and h from a clock's peak speed while it runs down.

Without its escapement a swing loses 2 mu/omega of peak speed at every turning point, so
the peak speed of each rising swing falls on a line, ``v_n = v_0 - (4 mu/omega) n``, and
the first one is the limit cycle's v_f = h^2 omega/(8 mu) + 2 mu/omega, the swing the
clock kept while it ran (MODEL.md, "The paper's numbers").  A least-squares line gives mu
from the slope and h from the intercept, with intervals from the line's standard errors
(t quantile) through the delta method.

Inputs: a CSV ``cycle,v_max`` or ``time,v_max`` (a video tracker's export; with times, the
cycles are counted from the median interval and omega = 2 pi / that interval), or a bag in
which a clock was stopped with ``stop_mode: run_down``: the twin's own motion
(``/clock_N/motion``, exact arcs), whose rising arcs after the clock's last kick give its
peak speeds exactly (an arc's radius).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from huygens_ros.errors import BagError
from huygens_ros.lab import logs
from huygens_ros.lab.calibrate.data import CalibrationError
from huygens_ros.lab.calibrate.timing import Estimate
from huygens_ros.ros import cdr, topics
from huygens_ros.sim.params import PAPER_OMEGA

MIN_POINTS = 5
T975 = {3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 8: 2.306, 10: 2.228, 15: 2.131, 20: 2.086,
        30: 2.042, 60: 2.0}


@dataclass
class Decay:
    cycles: np.ndarray
    v_max: np.ndarray
    omega: float
    source: str
    clock: str | None = None


def _t975(dof: int) -> float:
    keys = sorted(k for k in T975 if k <= dof)
    return T975[keys[-1]] if keys else 12.706


# -- reading ----------------------------------------------------------------------------------
def _csv(path: Path, omega: float) -> Decay:
    try:
        data = logs._read_bytes(path)
        rows, _ = logs._content(logs._text_lines(path, data))
    except logs.RecordingError as exc:
        raise CalibrationError(str(exc)) from None
    if not rows:
        raise CalibrationError(f"{path}: holds no data (only comments or blank lines)")
    line0, head = rows[0]
    names = [c.strip().lower() for c in head.split(",")]
    if "v_max" not in names or not ({"cycle", "time"} & set(names)):
        raise CalibrationError(f"{path}:{line0}: no header naming 'cycle,v_max' or "
                               f"'time,v_max' (got {head[:60]!r})")
    x_name = "cycle" if "cycle" in names else "time"
    ix, iv = names.index(x_name), names.index("v_max")
    xs, vs = [], []
    for line, text in rows[1:]:
        cells = [c.strip() for c in text.split(",")]
        if len(cells) != len(names):
            raise CalibrationError(f"{path}:{line}: {len(cells)} fields where the header has "
                                   f"{len(names)}")
        xs.append(_number(path, line, x_name, cells[ix]))
        v = _number(path, line, "v_max", cells[iv])
        if v <= 0.0:
            raise CalibrationError(f"{path}:{line}: v_max {cells[iv]!r} is not > 0")
        vs.append(v)
    if len(xs) < MIN_POINTS:
        raise CalibrationError(f"{path}: {len(xs)} peaks; at least {MIN_POINTS} are needed")
    x = np.array(xs)
    if np.any(np.diff(x) <= 0):
        i = int(np.argmax(np.diff(x) <= 0)) + 1
        raise CalibrationError(f"{path}:{rows[1 + i][0]}: {x_name} does not increase")
    if x_name == "time":
        step = float(np.median(np.diff(x)))
        cycles = np.round((x - x[0]) / step)
        return Decay(cycles, np.array(vs), 2.0 * math.pi / step, str(path))
    return Decay(x - x[0], np.array(vs), omega, str(path))


def _number(path: Path, line: int, name: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise CalibrationError(f"{path}:{line}: {name} {text[:40]!r} is not a number") from None
    if not math.isfinite(v):
        raise CalibrationError(f"{path}:{line}: {name} {text[:40]!r} is not finite")
    return v


def _align(pos: int, n: int) -> int:
    # CDR aligns from the end of the 4-byte encapsulation header.
    return 4 + -(-(pos - 4) // n) * n


def _motion_arcs(raw: bytes) -> np.ndarray:
    """A std_msgs/Float64MultiArray's numbers (CDR, little-endian): past its layout."""
    pos = 4
    (dims,) = struct.unpack_from("<I", raw, pos)
    pos += 4
    for _ in range(dims):
        (length,) = struct.unpack_from("<I", raw, pos)
        pos = _align(pos + 4 + length, 4) + 8  # label, then size and stride
    pos += 4  # data_offset
    (count,) = struct.unpack_from("<I", raw, pos)
    pos = _align(pos + 4, 8)
    return np.frombuffer(raw, dtype="<f8", count=count, offset=pos)


def _bag(path: Path) -> Decay:
    from huygens_ros.bag.reader import open_bag

    bag = open_bag(path)
    names = sorted({n for n in bag.topics if n.endswith("/motion")})
    last_kick: dict[str, int] = {}
    for _, _, _, raw in bag.messages([topics.IMPACTS]):
        name, stamp = cdr.parse_header(raw)
        last_kick[name] = stamp
    if not names or not last_kick:
        raise CalibrationError(f"{path}: no clock motion and impacts in the bag (record a run "
                               "with a clock stopped by stop_mode: run_down)")
    # The clock that stopped kicking first is the one run down.
    clock = min(last_kick, key=lambda k: last_kick[k])
    stop = last_kick[clock] / 1e9
    radii = []
    for _, _, _, raw in bag.messages([topics.motion(clock)]):
        arcs = _motion_arcs(raw).reshape(-1, 6)
        for t0, _t1, c, q0, v0, w in arcs:
            # A rising arc starting at the kick point after the stop: one peak per cycle.
            if t0 > stop and c < 0.0 and abs(q0 - c) < 1e-12 and v0 > 0.0:
                radii.append((t0, math.hypot(w * (q0 - c), v0), w))
    if len(radii) < MIN_POINTS:
        raise CalibrationError(f"{path}: {clock} has {len(radii)} swings after its last kick; "
                               f"at least {MIN_POINTS} are needed (was it run down?)")
    v = np.array([r[1] for r in radii])
    # Once at rest, the other clocks' knocks only stir it: the decay is the falling prefix.
    rising = np.nonzero(np.diff(v) >= 0.0)[0]
    v = v[: int(rising[0]) + 1] if len(rising) else v
    if len(v) < MIN_POINTS:
        raise CalibrationError(f"{path}: {clock}'s peak speed falls over {len(v)} swings "
                               f"after its last kick; at least {MIN_POINTS} are needed")
    return Decay(np.arange(len(v), dtype=float), v, float(radii[0][2]), str(path), clock)


def read(path: Path, *, omega: float = PAPER_OMEGA) -> Decay:
    try:
        if path.is_dir() or path.suffix == ".mcap":
            return _bag(path)
        return _csv(path, omega)
    except BagError as exc:
        raise CalibrationError(str(exc)) from None


# -- the line ---------------------------------------------------------------------------------
@dataclass
class DecayFit:
    mu: Estimate
    h: Estimate
    v_f: Estimate
    slope: float
    residual_sd: float
    omega: float
    points: int

    def record(self) -> dict[str, Any]:
        return {"mu": self.mu.record(), "h": self.h.record(), "v_f": self.v_f.record(),
                "slope_per_cycle": self.slope, "residual_sd": self.residual_sd,
                "omega": self.omega, "points": self.points}


def _h_of(mu: float, v_f: float, omega: float) -> float:
    return math.sqrt(max(0.0, 8.0 * mu * (v_f - 2.0 * mu / omega) / omega))


def fit(decay: Decay) -> DecayFit:
    x, v, w = decay.cycles, decay.v_max, decay.omega
    design = np.column_stack([np.ones_like(x), x])
    coef, *_ = np.linalg.lstsq(design, v, rcond=None)
    resid = v - design @ coef
    dof = len(x) - 2
    s2 = float(resid @ resid) / dof if dof > 0 else 0.0
    cov = s2 * np.linalg.inv(design.T @ design)
    t = _t975(dof)
    a, b = float(coef[0]), -float(coef[1])
    se_a, se_b = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
    mu = w * b / 4.0
    se_mu = w * se_b / 4.0
    h = _h_of(mu, a, w)
    # h's error from both coefficients (delta method, with their covariance).
    eps_a, eps_mu = 1e-7 * max(abs(a), 1e-12), 1e-7 * max(abs(mu), 1e-12)
    dh_da = (_h_of(mu, a + eps_a, w) - h) / eps_a
    dh_dmu = (_h_of(mu + eps_mu, a, w) - h) / eps_mu
    cov_a_mu = -w / 4.0 * cov[0, 1]
    var_h = dh_da**2 * cov[0, 0] + dh_dmu**2 * se_mu**2 + 2 * dh_da * dh_dmu * cov_a_mu
    se_h = math.sqrt(max(var_h, 0.0))
    if not mu > 0.0:
        raise CalibrationError(f"{decay.source}: the peak speed does not fall (slope "
                               f"{-b:+.3g} per cycle): not a free decay")
    return DecayFit(mu=Estimate(mu, mu - t * se_mu, mu + t * se_mu),
                    h=Estimate(h, max(0.0, h - t * se_h), h + t * se_h),
                    v_f=Estimate(a, a - t * se_a, a + t * se_a), slope=-b,
                    residual_sd=math.sqrt(s2), omega=w, points=len(x))


def load_decay_json(path: Path) -> tuple[float, float]:
    """(mu, h) from a decay.json that `calibrate --decay` wrote."""
    import json

    try:
        data = json.loads(path.read_text())
        return float(data["mu"]["value"]), float(data["h"]["value"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CalibrationError(f"{path}: not a decay.json ({exc})") from None
