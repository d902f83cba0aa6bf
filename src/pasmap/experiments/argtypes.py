"""Argument types shared by the ``pasmap`` commands: values checked with a clear message.

argparse turns the ``ArgumentTypeError`` raised here into ``pasmap ...: error: argument --name:
<message>`` and exit status 2, before any work starts.

The path types (:func:`input_path`, :func:`input_dir`, :func:`output_dir`) only refuse an empty
path; they mark what an option names, and :mod:`pasmap.cli` checks those paths on the disk (an
input exists, a folder is a folder, an output folder can be created and written) once every
option is parsed and before the command runs.
"""

from __future__ import annotations

import argparse
import math

from pasmap.errors import PasmapError

# Names for annotations only: ``pasmap --help`` must not pay for importing typing or pathlib.
TYPE_CHECKING = False
if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

__all__ = [
    "MAX_CARS",
    "MAX_SEED",
    "MAX_TRIALS",
    "PATH_TYPES",
    "input_dir",
    "input_path",
    "int_at_least",
    "int_in_range",
    "name_list",
    "open_fraction",
    "output_dir",
    "positive_float",
    "positive_int",
    "seed",
    "trial_count",
]

#: Largest seed every consumer accepts (scikit-learn's ``random_state`` needs < 2**32).
MAX_SEED = 2**32 - 1
#: Most extra cars of one kind (queued ahead, left lane) a simulated scene takes (``--lead-cars``).
MAX_CARS = 5
#: Most simulated trials a command accepts (ten times the paper's 1,440; memory grows with it).
MAX_TRIALS = 14_400


def int_in_range(minimum: int, maximum: int | None = None, what: str = "an integer") -> Callable[[str], int]:
    """An argparse type accepting integers in ``[minimum, maximum]`` (no upper bound if None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum:
            bound = "a positive integer" if minimum == 1 else f"at least {minimum}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum:,}, got {value:,}")
        return value

    return parse


def int_at_least(minimum: int, what: str = "an integer") -> Callable[[str], int]:
    """An argparse type accepting integers >= ``minimum``."""
    return int_in_range(minimum, None, what)


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type accepting finite numbers > 0."""
    value = _finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {value:g}")
    return value


def open_fraction(text: str) -> float:
    """An argparse type accepting numbers strictly between 0 and 1."""
    value = _finite_float(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must lie strictly between 0 and 1, got {value:g}")
    return value


#: A positive integer (counts, k, workers).
positive_int = int_at_least(1)
#: A seed in ``[0, 2**32 - 1]``.
seed = int_in_range(0, MAX_SEED, "an integer seed")
#: Simulated trials of a study that is split into train / validation / test: 10 to 14,400.
trial_count = int_in_range(10, MAX_TRIALS)


def _path(text: str) -> Path:
    from pathlib import Path

    if not text:
        raise argparse.ArgumentTypeError("expected a path, got ''")
    return Path(text)


def input_path(text: str) -> Path:
    """A file or folder that must exist (checked before the command runs)."""
    return _path(text)


def input_dir(text: str) -> Path:
    """A folder that must exist (checked before the command runs)."""
    return _path(text)


def output_dir(text: str) -> Path:
    """A folder the command writes into: a folder, or creatable (checked before it runs)."""
    return _path(text)


#: The path types, by what :mod:`pasmap.cli` checks of them.
PATH_TYPES: dict[Callable[[str], Path], str] = {input_path: "input", input_dir: "input folder", output_dir: "output"}


def name_list(text: str, option: str, known: Sequence[str], noun: str, *, or_else: str = "") -> tuple[str, ...]:
    """The names of a comma-separated option value, each one of ``known``, none twice, in order.

    Raises
    ------
    PasmapError
        ``"<option>: unknown <noun>(s) ...; choose from ..."`` when a name is not known or none is
        given (``or_else`` is appended to the choices, e.g. ``", or 'none'"``), and
        ``"<option>: the same <noun> is named twice in ..."`` on a repeated name.
    """
    wanted = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in wanted if name not in known]
    if unknown or not wanted:
        raise PasmapError(
            f"{option}: unknown {noun}(s) {', '.join(unknown) or '(none)'}; choose from {', '.join(known)}{or_else}"
        )
    if len(set(wanted)) != len(wanted):
        raise PasmapError(f"{option}: the same {noun} is named twice in {text!r}")
    return tuple(wanted)
