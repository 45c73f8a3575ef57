"""The twin's records: the reference core's crossings are the photogate's, to the ns."""

from __future__ import annotations

import numpy as np
from calibrate_helpers import BAGS, paper_case

from huygens_ros.lab.calibrate import twin
from huygens_ros.lab.synthetic import twin_crossings


def _bag_case() -> twin.Case:
    # config/paper_fig4_eps1.5e-4.yaml: omega 4.48814 / 4.48784, seed 1 for clocks and gate.
    return twin.Case(omega=4.48799, eps=0.00015, alpha=7e-4, rho=0.093, gate=1e-3,
                     phase2=2.5132741228718345)


def test_exact_record_is_the_recorded_graphs_photogate() -> None:
    stamps = twin_crossings(BAGS / "fig4_eps1.5e-4")
    rec = twin.exact_record(_bag_case(), 2000, seed=1)
    for k in (0, 1):
        bag = np.array(stamps[k + 1])
        mine = np.round(rec.times[k][: len(bag)] * 1e9).astype(np.int64)
        diff = np.abs(bag - mine)
        # A knock that lands between a kick and the gate moves that one crossing (< 1 us).
        assert np.count_nonzero(diff) <= 3 and diff.max() < 1000


def test_kernel_record_keeps_the_gate_lag_within_its_bound() -> None:
    stamps = twin_crossings(BAGS / "fig4_eps1.5e-4")
    rec = twin.record(_bag_case(), 2000, seed=1)
    for k in (0, 1):
        bag = np.array(stamps[k + 1]) / 1e9
        # The limit cycle's lag for a pumped swing: within 0.2 ms (twin.py's bound).
        assert np.abs(rec.times[k][: len(bag)] - bag).max() < 2e-4


def test_start_phase_restarts_the_twin_where_the_data_start() -> None:
    case = paper_case(1.5e-4, 0.0, gate=0.0)
    data = twin.record(case, 500, seed=1)
    again = twin.record(case.with_(phase2=twin.start_phase(data)), 500, seed=1)
    assert abs(twin.start_phase(data) - case.phase2) < 1e-3
    assert np.allclose(again.delay(1)[1], data.delay(1)[1], atol=1e-3)
