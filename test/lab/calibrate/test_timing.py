"""Gate error, rho and the common noise from the periods' moments."""

from __future__ import annotations

import math

import numpy as np
from calibrate_helpers import paper_case

from huygens_ros.lab.calibrate import timing, twin
from huygens_ros.lab.calibrate.data import from_times


def _inside(e: timing.Estimate, value: float) -> bool:
    return e.lo <= value <= e.hi


def test_gate_error_is_pinned_without_phase_noise() -> None:
    rec = twin.record(paper_case(5e-4, 0.0), 6000, seed=11)
    n = timing.noise(rec, 4.48799)
    assert _inside(n.gate, 1e-3) and n.gate.hi - n.gate.lo < 1e-4
    assert n.rho.lo == 0.0 and n.rho.hi < 0.01


def test_rho_is_recovered_and_the_gate_error_only_bounded_under_phase_noise() -> None:
    rec = twin.record(paper_case(1.5e-4, 0.093), 6000, seed=12)
    n = timing.noise(rec, 4.48799)
    assert _inside(n.rho, 0.093) and n.rho.hi - n.rho.lo < 0.02
    # 15 ms of phase noise a period against 1 ms of gate error: bounded, not pinned.
    assert _inside(n.gate, 1e-3) and n.gate.lo == 0.0
    assert _inside(n.common, 0.0)


def test_common_noise_is_found_in_what_the_clocks_share() -> None:
    omega, c = 4.48799, 0.05
    base = twin.record(paper_case(5e-4, 0.093), 6000, seed=13)
    rng = np.random.default_rng(5)
    shift = -np.cumsum(c * rng.standard_normal(6100)) / omega  # one draw per cycle number
    times = [t + shift[cy] for t, cy in zip(base.times, base.cycles, strict=True)]
    rec = from_times(times, base.cycles, source="test")
    n = timing.noise(rec, omega)
    assert _inside(n.common, c)
    assert _inside(n.rho, 0.093)
    assert math.isclose(n.common.value, c, rel_tol=0.25)
