"""Command-line value types shared by the launcher and the lock map: one line when wrong."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def integer(minimum: int, maximum: int | None = None, note: str = "") -> Callable[[str], int]:
    """An argparse type: an integer >= `minimum` (and <= `maximum`; `note` says why)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}: {text!r}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum}{note}: {text!r}")
        return value

    return parse


def number(minimum: float | None = None, note: str = "") -> Callable[[str], float]:
    """An argparse type: a finite number, >= `minimum` if given (`note` says why)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum:g}{note}: {text!r}")
        return value

    return parse


def names(text: str) -> tuple[str, ...]:
    """An argparse type: NAME[,NAME...], each non-empty, in the order given, once each."""
    items = [t.strip() for t in text.split(",")]
    if not all(items):
        raise argparse.ArgumentTypeError(f"an empty name in {text!r} (NAME[,NAME...])")
    return tuple(dict.fromkeys(items))
