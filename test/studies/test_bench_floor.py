"""The message floor sends exactly the counts it is given, spread over the steps."""

from __future__ import annotations

import pytest

from huygens_ros.studies.bench_floor import Spread


@pytest.mark.parametrize(("total", "steps"), [(0, 10), (126, 1000), (1000, 1000),
                                              (8003, 1000), (5, 3), (999, 1000)])
def test_a_spread_sends_its_total_exactly_and_evenly(total: int, steps: int) -> None:
    s = Spread(total, steps)
    sent = [s.take() for _ in range(steps)]
    assert sum(sent) == total
    assert max(sent) - min(sent) <= 1
