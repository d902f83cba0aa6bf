"""Argument types shared by the ``pasmap`` commands: integers checked with a clear message."""

from __future__ import annotations

import argparse
from collections.abc import Callable

__all__ = ["int_at_least", "positive_int", "seed"]


def int_at_least(minimum: int, what: str = "an integer") -> Callable[[str], int]:
    """An argparse type accepting integers >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum:
            bound = "a positive integer" if minimum == 1 else f"at least {minimum}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {value}")
        return value

    return parse


#: A positive integer (counts, k, workers).
positive_int = int_at_least(1)
#: A non-negative integer seed.
seed = int_at_least(0, "an integer seed")
