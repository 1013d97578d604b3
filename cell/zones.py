"""The interlocks with the line: the cell tells the PLC before the tool enters a zone and after it has
left it (docs/plc-interface.md); the controller's LineZones speaks them on the PLC's words."""

from __future__ import annotations

from typing import Protocol

from vision.recipes import Recipe


class Zones(Protocol):
    def enter_pallet(self) -> None: ...

    def leave_pallet(self) -> None: ...

    def enter_conveyor(self, recipe: Recipe) -> None: ...  # waits until the conveyor may take this wicket type

    def leave_conveyor(self) -> None: ...  # after the release: the wicket is on the conveyor

    def holder_spacing_mm(self, recipe: Recipe) -> float: ...  # where the holders stand for it: releases plan on it


class NoLine:
    """No line around the cell (a bench, a test of the motion alone): every zone is free."""

    def enter_pallet(self) -> None: ...

    def leave_pallet(self) -> None: ...

    def enter_conveyor(self, recipe: Recipe) -> None: ...

    def leave_conveyor(self) -> None: ...

    def holder_spacing_mm(self, recipe: Recipe) -> float:
        return recipe.pin_spacing_mm  # holders set as the recipe says


class PalletZone:
    """The pallet zone told once on the way in and once on the way out, however many moves lie between:
    the way out is told only once the tool is above the zone (a skip leaves it down at a close-up, from
    where the next pick goes on)."""

    def __init__(self, zones: Zones) -> None:
        self.zones = zones
        self.inside = False

    def enter(self) -> None:
        if not self.inside:
            self.zones.enter_pallet()
            self.inside = True

    def leave(self) -> None:
        if self.inside:
            self.zones.leave_pallet()
            self.inside = False

    def backed_out(self) -> None:
        """The tool stands above the zone, whatever was told before (a new cycle after a stop does not
        know what the last one told)."""
        self.zones.leave_pallet()
        self.inside = False
