"""Wicket types (recipes): the geometry of a wicket, its marker and its pins."""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_PAYLOAD_KG = 2.0  # what a recipe that names none lifts


@dataclass(frozen=True)
class MarkerSpec:
    dictionary: str  # an OpenCV predefined dictionary name, e.g. DICT_4X4_250
    id: int
    size_mm: float  # side of the black square


@dataclass(frozen=True)
class PinLayout:
    """Where the pins stand in the marker frame: search-region centres at (+a, -b) and (-a, -b)."""

    a_mm: float
    b_mm: float
    search_region_mm: tuple[float, float]  # width along marker x, height along marker y
    height_mm: float  # pin tops above the marker plane


@dataclass(frozen=True)
class PinSpec:
    top_diameter_mm: float = 19.8
    grip_offset_mm: float = 25.0  # from the top centre down the axis to the gripping point
    head_thickness_mm: float = 2.0
    shaft_diameter_mm: float = 6.0


@dataclass(frozen=True)
class WicketSize:
    width_mm: float  # along the pin line (marker x)
    length_mm: float  # across it (marker y)


@dataclass(frozen=True)
class Recipe:
    name: str
    marker: MarkerSpec
    pins: PinLayout
    pin: PinSpec
    wicket: WicketSize
    number: int | None = None
    payload_kg: float = DEFAULT_PAYLOAD_KG
    finger_spacing_mm: float | None = None  # None: the nominal pin spacing 2a

    @property
    def pin_spacing_mm(self) -> float:
        return 2.0 * self.pins.a_mm

    @property
    def type_spacing_mm(self) -> float:
        """Where fingers set up for this type stand apart: its finger spacing, else its pins' nominal spacing."""
        return self.finger_spacing_mm or self.pin_spacing_mm

    @property
    def marker_key(self) -> tuple[str, int]:
        return (self.marker.dictionary, self.marker.id)


DEFAULT_PIN = PinSpec()


@dataclass(frozen=True)
class RecipeBook:
    """All known recipes, looked up by marker (dictionary, id), by number or by name."""

    recipes: tuple[Recipe, ...]

    def by_marker(self, dictionary: str, marker_id: int) -> Recipe | None:
        for recipe in self.recipes:
            if recipe.marker_key == (dictionary, marker_id):
                return recipe
        return None

    def by_number(self, number: int) -> Recipe | None:
        return next((r for r in self.recipes if r.number == number), None)

    def by_name(self, name: str) -> Recipe | None:
        return next((r for r in self.recipes if r.name == name), None)

    @property
    def dictionaries(self) -> tuple[str, ...]:
        return tuple(sorted({r.marker.dictionary for r in self.recipes}))
