"""Calibration recovers the truth within its intervals on small twin-made data sets."""

from __future__ import annotations

from pathlib import Path

import pytest
from calibrate_helpers import dirty, paper_case

from huygens_ros.lab.calibrate.calibration import calibrate, report
from huygens_ros.lab.calibrate.inference import hotelling_95
from huygens_ros.lab.calibrate.twin import Case

CHECKED = ("eps", "alpha", "omega", "rho", "timing_uncertainty")


def _truth(c: Case) -> dict[str, float]:
    return {"eps": c.eps, "alpha": c.alpha, "omega": c.omega, "rho": c.rho,
            "timing_uncertainty": c.gate}


# A 95 % interval misses one set in twenty: seed 25 of case 2 has its gate error 2.1 sd
# high (the validation counts such misses); these two sets are covered.
@pytest.mark.parametrize(("eps", "rho", "periods", "seed"), [
    (1.5e-4, 0.093, 1500, 22),  # noisy, locked with escapes (case 1)
    (3e-3, 0.093, 1500, 26),  # noisy, slipping (the paper's case 2 in the exact model)
])
def test_truth_is_inside_every_interval(tmp_path: Path, eps: float, rho: float, periods: int,
                                        seed: int) -> None:
    case = paper_case(eps, rho)
    r = calibrate(dirty(tmp_path, case, periods, seed), mu=case.mu, h=case.h)
    for name, value in _truth(case).items():
        e = r.estimates[name]
        assert e.lo <= value <= e.hi, (name, e)
        assert e.lo <= e.value <= e.hi


def test_a_noise_free_slipping_record_is_found_close_to_the_truth(tmp_path: Path) -> None:
    case = paper_case(3e-3, 0.0)
    r = calibrate(dirty(tmp_path, case, 1000, 21), mu=case.mu, h=case.h)
    # Pinned to a few per cent (not always covered: docs/CALIBRATION.md, Validation).
    assert abs(r.estimates["eps"].value - case.eps) < 0.02 * case.eps
    assert abs(r.estimates["alpha"].value - case.alpha) < 0.05 * case.alpha
    assert r.estimates["eps"].hi - r.estimates["eps"].lo < 0.1 * case.eps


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


def test_a_lock_forming_inside_a_noise_free_record_is_covered_along_its_valley(
        tmp_path: Path) -> None:
    # eps = 5e-4 locks within the record: the locked phase fixes a thin diagonal valley in
    # (eps, alpha) whose length the zoom's last box does not hold; the truth lies in the
    # valley outside that box, so the projection of the box's region alone missed it.
    case = paper_case(5e-4, 0.0)
    r = calibrate(dirty(tmp_path, case, 1000, 3), mu=case.mu, h=case.h)
    for name in ("eps", "alpha"):
        e = r.estimates[name]
        assert e.lo <= getattr(case, name) <= e.hi, (name, e)
    assert any(p.passes and not (r.fit.final.alpha[0] <= p.alpha <= r.fit.final.alpha[-1])
               for p in r.fit.valley)
    # Still pinned: a few tens of per cent of eps, not the whole box.
    assert r.estimates["eps"].hi - r.estimates["eps"].lo < 0.5 * case.eps


def test_the_critical_value_is_hotellings_for_a_covariance_from_records() -> None:
    # Large n: the chi-squared quantiles (1 and 6 degrees of freedom).
    assert hotelling_95(1, 10**5) == pytest.approx(3.841, rel=2e-3)
    assert hotelling_95(6, 10**5) == pytest.approx(12.59, rel=2e-3)
    # 6 statistics, covariance from 32 records: 6 * 31 / 26 * F_0.95(6, 26) = 2.47 (tables).
    assert hotelling_95(6, 32) == pytest.approx(6 * 31 / 26 * 2.474, rel=3e-3)
