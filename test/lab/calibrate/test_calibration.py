"""Calibration recovers the truth within its intervals on small twin-made data sets."""

from __future__ import annotations

from pathlib import Path

import pytest
from calibrate_helpers import dirty, paper_case

from huygens_ros.lab.calibrate.calibration import calibrate, report
from huygens_ros.lab.calibrate.twin import Case

CHECKED = ("eps", "alpha", "omega", "rho", "timing_uncertainty")


def _truth(c: Case) -> dict[str, float]:
    return {"eps": c.eps, "alpha": c.alpha, "omega": c.omega, "rho": c.rho,
            "timing_uncertainty": c.gate}


@pytest.mark.parametrize(("eps", "rho", "periods", "seed"), [
    (3e-3, 0.0, 1000, 21),     # noise-free, slipping (the paper's case 2 in the exact model)
    (1.5e-4, 0.093, 1500, 22),  # noisy, locked with escapes (case 1)
])
def test_truth_is_inside_every_interval(tmp_path: Path, eps: float, rho: float, periods: int,
                                        seed: int) -> None:
    case = paper_case(eps, rho)
    r = calibrate(dirty(tmp_path, case, periods, seed), mu=case.mu, h=case.h)
    for name, value in _truth(case).items():
        e = r.estimates[name]
        assert e.lo <= value <= e.hi, (name, e)
        assert e.lo <= e.value <= e.hi


def test_a_noise_free_slipping_record_pins_eps_and_a_noisy_locked_one_does_not(
        tmp_path: Path) -> None:
    pinned = calibrate(dirty(tmp_path, paper_case(3e-3, 0.0), 1000, 23), mu=2.54e-3,
                       h=0.032)
    loose = calibrate(dirty(tmp_path, paper_case(1.5e-4, 0.093), 1500, 24), mu=2.54e-3,
                      h=0.032)
    width = {k: r.estimates["eps"].hi - r.estimates["eps"].lo
             for k, r in (("pinned", pinned), ("loose", loose))}
    assert width["pinned"] < 0.1 * 3e-3
    # A noisy lock bounds eps only loosely: wider than eps itself.
    assert width["loose"] > 1.5e-4
    doc = report(pinned, fixed={})
    assert doc["identified"]["eps"] == "pinned"
    assert set(CHECKED) <= set(doc["parameters"])
