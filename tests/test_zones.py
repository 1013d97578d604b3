"""Where the cell plans a release's holders (cell/controller.py LineZones, cell/zones.py NoLine)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, cast

from cell.controller import LineZones
from cell.zones import NoLine
from vision.config import NEW_TYPES, load_recipe

TAUGHT = load_recipe(NEW_TYPES / "t-narrow.yaml")


def _line(placing_recipe: int, holder_spacing_ds: int, connected: bool = True) -> LineZones:
    """The zones over a PLC link whose last read words are these."""
    link = SimpleNamespace(
        connected=connected,
        plc=SimpleNamespace(holder_spacing_ds=holder_spacing_ds),
        confirmed=SimpleNamespace(placing_recipe=placing_recipe),
    )
    return LineZones(cast(Any, link), wait_s=None)


def test_a_release_is_planned_on_the_holders_as_the_plc_set_them_for_the_recipe() -> None:
    """The line's table holds the type at 170.6 mm, the recipe 170.0: the holders stand where the PLC says."""
    assert _line(TAUGHT.number or 0, 1706).holder_spacing_mm(TAUGHT) == 170.6


def test_holders_not_yet_set_for_the_recipe_are_planned_at_its_pin_spacing() -> None:
    assert _line(TAUGHT.number or 0, 0).holder_spacing_mm(TAUGHT) == TAUGHT.pin_spacing_mm  # not set yet
    assert _line(4, 1706).holder_spacing_mm(TAUGHT) == TAUGHT.pin_spacing_mm  # set for another recipe
    assert _line(TAUGHT.number or 0, 1706, connected=False).holder_spacing_mm(TAUGHT) == TAUGHT.pin_spacing_mm
    assert NoLine().holder_spacing_mm(TAUGHT) == TAUGHT.pin_spacing_mm
