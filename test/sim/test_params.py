"""Parameter validation and the paper's unit conversions."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from huygens_ros.errors import ParameterError
from huygens_ros.sim.params import (
    PAPER_OMEGA,
    ClockParams,
    WallParams,
    eps_from_period_difference,
    eps_from_seconds_per_day,
    seconds_per_day_from_eps,
)
from huygens_ros.sim.wall import Wall


@pytest.mark.parametrize(
    ("field", "value", "valid"),
    [
        ("omega", 0.0, "> 0"),
        ("omega", -4.0, "> 0"),
        ("omega", math.nan, "finite"),
        ("omega", math.inf, "finite"),
        ("mu", -1e-3, ">= 0"),
        ("h", 0.0, "> 0"),
        ("h", -0.03, "> 0"),
        ("noise", -0.01, ">= 0"),
        ("amplitude", 0.0, "> 0"),
        ("stop_at_period", -1, ">= 0"),
        ("stop_mode", "drop", "hold"),
    ],
)
def test_bad_clock_parameter_names_itself_and_its_range(field: str, value: Any,
                                                        valid: str) -> None:
    with pytest.raises(ParameterError) as err:
        ClockParams(**{field: value})
    assert err.value.name == field
    assert valid in err.value.valid
    assert field in str(err.value) and valid in str(err.value)


@pytest.mark.parametrize(
    ("alpha", "name", "valid"),
    [
        (np.zeros((2, 3)), "alpha", "square"),
        (np.zeros(2), "alpha", "square"),
        (np.zeros((1, 1)), "clocks", ">= 2"),
        ([[0.0, math.nan], [1e-3, 0.0]], "alpha", "finite"),
        ([[0.0, math.inf], [1e-3, 0.0]], "alpha", "finite"),
        ([[1e-3, 1e-3], [1e-3, 0.0]], "alpha", "diagonal"),
    ],
)
def test_bad_wall_names_itself_and_its_range(alpha: npt.ArrayLike, name: str,
                                             valid: str) -> None:
    with pytest.raises(ParameterError) as err:
        WallParams(alpha=alpha)
    assert err.value.name == name
    assert valid in str(err.value)


@pytest.mark.parametrize("make", [WallParams.uniform, WallParams.chain])
def test_fewer_than_two_clocks_is_refused(make: Callable[[int, float], WallParams]) -> None:
    with pytest.raises(ParameterError, match="clocks.*>= 2"):
        make(1, 7e-4)


def test_nan_coupling_is_refused_by_the_builders() -> None:
    with pytest.raises(ParameterError, match="alpha"):
        WallParams.uniform(2, math.nan)
    with pytest.raises(ParameterError, match="alpha"):
        WallParams.chain(3, math.inf)


def test_wall_refuses_mismatched_sizes_and_bad_seed() -> None:
    pair = [ClockParams(), ClockParams()]
    with pytest.raises(ParameterError, match="alpha"):
        Wall(pair, WallParams.uniform(3, 7e-4))
    with pytest.raises(ParameterError, match="seed"):
        Wall(pair, WallParams.uniform(2, 7e-4), seed=-1)
    with pytest.raises(ParameterError, match="clocks"):
        Wall(pair[:1], WallParams.uniform(2, 7e-4))


def test_116_seconds_per_day_is_eps_3e_3() -> None:
    # The paper: eps = 3e-3 "corresponding to a natural delay of 116 s per day".
    assert round(seconds_per_day_from_eps(3e-3, PAPER_OMEGA)) == 116
    assert eps_from_seconds_per_day(116.0, PAPER_OMEGA) == pytest.approx(3e-3, rel=5e-3)


def test_dt_2e_4_is_eps_6_4e_4_and_24_6_seconds_per_day() -> None:
    eps = eps_from_period_difference(2e-4, 1.4)
    assert f"{eps:.1e}" == "6.4e-04"
    # 24.6 s/day comes from the rounded eps = 6.4e-4; the unrounded 6.41e-4 gives 24.69.
    assert f"{seconds_per_day_from_eps(6.4e-4, PAPER_OMEGA):.1f}" == "24.6"
    assert seconds_per_day_from_eps(eps, PAPER_OMEGA) == pytest.approx(24.686, abs=1e-3)


def test_eps_1_5e_4_is_5_8_not_2_9_seconds_per_day() -> None:
    # The paper prints 2.9 s/day: half of the conversion that gives its own 116 s/day.
    assert seconds_per_day_from_eps(1.5e-4, PAPER_OMEGA) == pytest.approx(5.775, abs=1e-3)


def test_conversions_invert() -> None:
    for s in (2.9, 24.6, 116.0):
        eps = eps_from_seconds_per_day(s, PAPER_OMEGA)
        assert seconds_per_day_from_eps(eps, PAPER_OMEGA) == pytest.approx(s, rel=1e-12)


def test_v_f_and_period_of_the_paper_clock() -> None:
    c = ClockParams()
    assert c.period == pytest.approx(1.4, abs=1e-6)
    assert c.v_f == pytest.approx(0.22730, abs=1e-5)


@pytest.mark.parametrize("mu", [0.0, 0.032 * PAPER_OMEGA / 4.0, 1e10])
def test_a_clock_without_a_limit_cycle_is_refused(mu: float) -> None:
    """v_f needs 0 < mu < h*omega/4 (mu = 0 divided by zero; above, no swing reaches a kick)."""
    with pytest.raises(ParameterError) as err:
        _ = ClockParams(mu=mu).v_f
    assert err.value.name == "mu" and "h*omega/4" in err.value.valid
    assert ClockParams(mu=mu, amplitude=0.3).mu == mu  # a given start needs no limit cycle
