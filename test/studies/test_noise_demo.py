"""noise_demo --common: the locked periods' correlation against the wall's common noise."""

from __future__ import annotations

import pytest

from huygens_ros.studies import noise_demo


def test_common_noise_correlates_the_locked_periods() -> None:
    own = noise_demo.correlation_case(0.0, 1.5e-4, 20000, 1, 7e-4, 0.093, 1e-3)
    wall = noise_demo.correlation_case(0.3, 1.5e-4, 20000, 1, 7e-4, 0.093, 1e-3)
    assert own["correlation"] is not None and wall["correlation"] is not None
    assert own["correlation"] < 0.7 < 0.9 < wall["correlation"]
    # The lock is the same: common rotations leave the phase difference alone.
    assert wall["plateaus"] >= 1 and own["plateaus"] >= 1
    assert wall["period_std"] is not None and own["period_std"] is not None
    assert wall["period_std"] > 2 * own["period_std"]
    rows = noise_demo.correlation_table([own, wall])
    assert len(rows) == 4 and rows[2].startswith("| 0.00015 | 0 |")


@pytest.mark.parametrize("bad", [["--common", "-0.1"], ["--common", "0.1", "--jitter", "-1"],
                                 ["--common", "0.1", "--periods", "10"]])
def test_the_common_mode_refuses_bad_values(bad: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        noise_demo.main(bad)
    assert exc.value.code == 2
