"""``argtypes.name_list``: comma-separated names checked against the known ones."""

from __future__ import annotations

import pytest

from pasmap.errors import PasmapError
from pasmap.experiments.argtypes import name_list

KNOWN = ("north", "south", "east")


def test_names_come_back_stripped_and_in_the_given_order() -> None:
    assert name_list(" east, north ,", "--sides", KNOWN, "side") == ("east", "north")


@pytest.mark.parametrize("text", ["west", "north,west", "", " , "])
def test_unknown_or_no_name_is_refused_with_the_choices(text: str) -> None:
    with pytest.raises(PasmapError, match=r"^--sides: unknown side\(s\) .*; choose from north, south, east, or x$"):
        name_list(text, "--sides", KNOWN, "side", or_else=", or x")


def test_a_repeated_name_is_refused() -> None:
    with pytest.raises(PasmapError, match=r"^--sides: the same side is named twice in 'south,south'$"):
        name_list("south,south", "--sides", KNOWN, "side")
