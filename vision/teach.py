"""Teaching a wicket type from overview images: its pins measured in its marker's frame.

The exact inverse of `vision/wickets.py: regions_in_view`, which predicts the pin tops of a marker at
(+a, -b, height) and (-a, -b, height) of its frame: with the tops measured at (x+, y+, z+) and
(x-, y-, z-), a = (x+ - x-) / 2, b = -(y+ + y-) / 2 and height = (z+ + z-) / 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision.camera import CameraModel
from vision.errors import VisionError
from vision.geometry import Array, apply_transform, invert_transform
from vision.images import check_image
from vision.markers import MarkerDetection, detect_markers
from vision.pins import PinMeasurement, measure_pins
from vision.recipes import MarkerSpec, PinLayout, PinSpec, Recipe, WicketSize
from vision.wickets import SIDES, AssignmentTolerances

# A top measured 10 % off the recipe's diameter is another pin: its scale, not its height, is off. The
# diameter is read against the marker plane (below), which makes a top `height` above it read larger
# by height / distance: 1.5 % for 10 mm from 650 mm, 9 % for a 60 mm pin.
DIAMETER_SHARE = 0.10
# How far apart the images' values may lie (max - min) before the teach refuses them: beyond what the
# overview's measurement explains. Three views of one still wicket on the twin lay at most 1.1 mm apart
# in a and b and 3.3 mm in height (docs/recipes.md; the height leans on the marker's tilt, which one
# 30 mm marker resolves less well than its position); the bounds are about twice that. A pin moved by
# a wrinkle, or a view of another wicket of the type, moves a or b by more.
AGREEMENT_MM = {"a_mm": 3.0, "b_mm": 3.0, "height_mm": 6.0}
REGION_STEP_MM = 5.0  # search regions are rounded up to this
SPREADS_FOR_REGION = 3.0  # the taught centre's own uncertainty: this many of its spreads


@dataclass(frozen=True)
class TaughtView:
    """One image's measurement: the marker and the two pins, their tops in the marker frame."""

    source: str
    marker: MarkerDetection
    pins: tuple[PinMeasurement, PinMeasurement]  # at +a, at -a
    tops_mm: tuple[Array, Array]  # marker frame
    diameters_mm: tuple[float, float]  # the tops' diameters read against the marker plane

    @property
    def values(self) -> dict[str, float]:
        plus, minus = self.tops_mm
        return {
            "a_mm": float(plus[0] - minus[0]) / 2,
            "b_mm": -float(plus[1] + minus[1]) / 2,
            "height_mm": float(plus[2] + minus[2]) / 2,
            "spacing_mm": float(np.linalg.norm(plus - minus)),
        }


@dataclass(frozen=True)
class TaughtValue:
    mean: float
    spread: float | None  # sample standard deviation over the images; None from one image
    values: tuple[float, ...]  # per image


@dataclass(frozen=True)
class TaughtType:
    views: tuple[TaughtView, ...]
    values: dict[str, TaughtValue]  # a_mm, b_mm, height_mm, spacing_mm
    search_region_mm: tuple[float, float]

    def recipe(
        self,
        name: str,
        number: int,
        marker: MarkerSpec,
        pin: PinSpec,
        wicket: WicketSize,
        payload_kg: float,
    ) -> Recipe:
        """The recipe these values make, rounded to 0.1 mm (below what the overview resolves)."""

        def rounded(key: str) -> float:
            return round(self.values[key].mean, 1)

        return Recipe(
            name=name,
            number=number,
            marker=marker,
            pins=PinLayout(rounded("a_mm"), rounded("b_mm"), self.search_region_mm, rounded("height_mm")),
            pin=pin,
            wicket=wicket,
            payload_kg=payload_kg,
            finger_spacing_mm=rounded("spacing_mm"),
        )


def _side_name(side: int) -> str:
    return "+a" if side > 0 else "-a"


def on_marker_plane(marker: MarkerDetection, point_mm: Array) -> tuple[Array, float]:
    """Where the viewing ray through a point (camera frame) meets the marker plane (marker frame), and
    how many times as far from the camera that is as the point: free of the scale a head's size gives."""
    to_marker = invert_transform(marker.T_camera_marker)
    origin = to_marker[:3, 3]
    direction = to_marker[:3, :3] @ point_mm
    reach = -float(origin[2]) / float(direction[2])
    return origin + reach * direction, reach


def _distinct_heads(pins: list[PinMeasurement], pin: PinSpec) -> list[PinMeasurement]:
    """One measurement per head: a head found at both blob thresholds, with ellipses too unlike to be
    merged there, is measured twice; two heads' tops cannot lie closer than a head's diameter."""
    kept: list[PinMeasurement] = []
    for measured in sorted(pins, key=lambda p: p.residual_px):
        if all(np.linalg.norm(measured.top_center_mm - other.top_center_mm) >= pin.top_diameter_mm for other in kept):
            kept.append(measured)
    return kept


def teach_view(
    image: np.ndarray, camera: CameraModel, marker: MarkerSpec, pin: PinSpec, wicket: WicketSize, source: str
) -> TaughtView:
    """The marker and both pins of one well-placed wicket in one overview image; a VisionError naming
    the image when the marker is not there once, a side holds no pin or two, or a top is not the
    recipe's size."""
    image = check_image(image, camera, source)
    found = [
        m for m in detect_markers(image, camera, None, marker.size_mm, marker.dictionary) if m.marker_id == marker.id
    ]
    if not found:
        raise VisionError(f"{source}: marker {marker.dictionary} id {marker.id} not found")
    if len(found) > 1:
        raise VisionError(
            f"{source}: marker {marker.dictionary} id {marker.id} found {len(found)} times: "
            "teach from images of one wicket"
        )
    detection = found[0]
    depth = float(detection.center_mm[2])
    pins = _distinct_heads(measure_pins(image, camera, pin, (0.7 * depth, 1.3 * depth)), pin)
    chosen: list[tuple[PinMeasurement, float]] = []
    for side in SIDES:
        on_side = []
        for measured in pins:
            spot, reach = on_marker_plane(detection, measured.top_center_mm)
            if side * spot[0] > 0 and abs(spot[0]) <= wicket.width_mm / 2 and abs(spot[1]) <= wicket.length_mm / 2:
                on_side.append((measured, pin.top_diameter_mm * reach))
        where = (
            f"on the {_side_name(side)} side of marker {marker.id} "
            f"(within the wicket's {wicket.width_mm:g} x {wicket.length_mm:g} mm)"
        )
        if not on_side:
            raise VisionError(f"{source}: no pin found {where}")
        if len(on_side) > 1:
            raise VisionError(
                f"{source}: ambiguous: {len(on_side)} pins {where}: "
                "which one is the wicket's is not for the teach to guess"
            )
        measured, diameter = on_side[0]
        if abs(diameter - pin.top_diameter_mm) > DIAMETER_SHARE * pin.top_diameter_mm:
            raise VisionError(
                f"{source}: the {_side_name(side)} pin's top measures {diameter:.1f} mm across, not the recipe's "
                f"{pin.top_diameter_mm:g} mm (within {DIAMETER_SHARE:.0%}): give the pin's own top diameter"
            )
        chosen.append(on_side[0])
    to_marker = invert_transform(detection.T_camera_marker)
    (plus, d_plus), (minus, d_minus) = chosen
    tops = (apply_transform(to_marker, plus.top_center_mm), apply_transform(to_marker, minus.top_center_mm))
    return TaughtView(source, detection, (plus, minus), tops, (d_plus, d_minus))


def _region_side_mm(spread: float | None, tolerances: AssignmentTolerances, pin: PinSpec) -> float:
    """A region holds a whole head as far from its spot as the assignment accepts (the transport's
    wrinkles and the overview's own error), widened by the taught centre's uncertainty."""
    half = tolerances.spot_mm + pin.top_diameter_mm / 2 + SPREADS_FOR_REGION * (spread or 0.0)
    return 2 * REGION_STEP_MM * math.ceil(half / REGION_STEP_MM)


def teach(views: list[TaughtView], pin: PinSpec, tolerances: AssignmentTolerances | None = None) -> TaughtType:
    """The mean of the views' values, their spreads and the search region they need; a VisionError naming
    the images when they disagree beyond what the measurement explains (`AGREEMENT_MM`)."""
    if not views:
        raise VisionError("no image to teach from")
    tol = tolerances or AssignmentTolerances()
    values: dict[str, TaughtValue] = {}
    for key in ("a_mm", "b_mm", "height_mm", "spacing_mm"):
        per_view = tuple(view.values[key] for view in views)
        bound = AGREEMENT_MM.get(key)
        if bound is not None and max(per_view) - min(per_view) > bound:
            listed = ", ".join(f"{value:.1f} mm in {view.source}" for view, value in zip(views, per_view, strict=True))
            raise VisionError(
                f"the images disagree on {key.removesuffix('_mm')}: {listed}; more than the {bound:g} mm the "
                "measurement explains (the wicket moved between the images, or one view is not of it)"
            )
        spread = float(np.std(per_view, ddof=1)) if len(per_view) > 1 else None
        values[key] = TaughtValue(float(np.mean(per_view)), spread, per_view)
    region = (
        _region_side_mm(values["a_mm"].spread, tol, pin),
        _region_side_mm(values["b_mm"].spread, tol, pin),
    )
    return TaughtType(tuple(views), values, region)
