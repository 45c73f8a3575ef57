"""Command-line value types: the value, or one line saying what is wrong."""

from __future__ import annotations

import argparse

import pytest

from huygens_ros.cli import args as cli_args


def test_integer_takes_values_from_its_minimum() -> None:
    assert cli_args.integer(0)("0") == 0
    assert cli_args.integer(1)("250000") == 250000
    with pytest.raises(argparse.ArgumentTypeError, match=r"must be >= 1: '0'"):
        cli_args.integer(1)("0")
    with pytest.raises(argparse.ArgumentTypeError, match="not an integer: '1.5'"):
        cli_args.integer(0)("1.5")


def test_number_is_finite_and_above_its_minimum() -> None:
    assert cli_args.number()("-2.5") == -2.5
    assert cli_args.number(0.0)("0") == 0.0
    with pytest.raises(argparse.ArgumentTypeError, match="not a finite number"):
        cli_args.number()("nan")
    with pytest.raises(argparse.ArgumentTypeError, match="not a number: 'x'"):
        cli_args.number()("x")
    with pytest.raises(argparse.ArgumentTypeError, match=r">= 0 \(0 = fast\): '-1'"):
        cli_args.number(0.0, " (0 = fast)")("-1")


def test_integer_may_have_a_maximum() -> None:
    assert cli_args.integer(2, 16)("16") == 16
    with pytest.raises(argparse.ArgumentTypeError, match=r"must be <= 16 \(why\): '17'"):
        cli_args.integer(2, 16, " (why)")("17")
