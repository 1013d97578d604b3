"""Finding wickets: marker -> search regions (thesis eq. 4.10-4.14, in 3D) -> pins -> assignment.

Pins are assigned only inside their own marker's regions and only when their 3D position fits the
wicket (height over the marker plane, distance from the predicted spot, spacing to the partner);
a region whose candidates these checks cannot separate is reported ambiguous, never guessed. A pin
outside the image, predicted from the marker frame, is assigned by the same checks in a later image
(`assign_predicted`: the cell's close-up).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import cv2
import numpy as np

from vision.camera import CameraModel
from vision.geometry import Array, apply_transform, invert_transform
from vision.grip import CommonGrip, common_grip
from vision.images import check_image
from vision.markers import MarkerDetection, detect_markers
from vision.pins import PinMeasurement, expected_diameter_px, find_candidates, measure_blob
from vision.recipes import Recipe, RecipeBook

SIDES = (+1, -1)  # the pin at +a first, then the one at -a
AMBIGUOUS_CANDIDATES = "ambiguous: two candidates in a region fit the wicket"


@dataclass(frozen=True)
class AssignmentTolerances:
    height_mm: float = 30.0  # |pin top height over the marker plane - recipe height|
    spacing_mm: float = 40.0  # |pin spacing - 2a|
    # In the marker plane, from the predicted spot: wrinkles move a pin up to 15 mm, and the marker's
    # pose and the pin's own measurement from the first distance add a few mm.
    spot_mm: float = 22.0


@dataclass(frozen=True)
class SearchRegion:
    side: int
    center_mm: Array  # predicted pin top, camera frame
    corners_mm: Array = field(repr=False)  # 4 x 3, camera frame, at the pins' height
    polygon_px: Array = field(repr=False)  # 4 x 2 raw pixels

    def contains_px(self, pixel: tuple[float, float]) -> bool:
        return cv2.pointPolygonTest(self.polygon_px.astype(np.float32), (float(pixel[0]), float(pixel[1])), False) >= 0

    def contains_any_px(self, points: Array) -> bool:
        """Whether any of these pixels lies in the region."""
        lo, hi = self.polygon_px.min(axis=0), self.polygon_px.max(axis=0)
        near = points[np.all((points >= lo) & (points <= hi), axis=1)]
        return any(self.contains_px(p) for p in near[:: max(len(near) // 32, 1)])


@dataclass(frozen=True)
class Wicket:
    recipe: Recipe
    marker: MarkerDetection
    pins: tuple[PinMeasurement, PinMeasurement]  # at +a, at -a
    grip: CommonGrip


@dataclass(frozen=True)
class IncompleteWicket:
    marker: MarkerDetection
    reason: str
    pins: tuple[PinMeasurement | None, PinMeasurement | None] = (None, None)


@dataclass(frozen=True)
class WicketSearch:
    wickets: tuple[Wicket, ...]
    incomplete: tuple[IncompleteWicket, ...]
    markers: tuple[MarkerDetection, ...]
    regions: dict[int, tuple[SearchRegion, SearchRegion]] = field(repr=False)  # by marker index


def search_regions(marker: MarkerDetection, recipe: Recipe, camera: CameraModel) -> tuple[SearchRegion, SearchRegion]:
    """The two regions at (+a, -b) and (-a, -b) of the marker frame, at the pins' height, projected."""
    return regions_in_view(marker.T_camera_marker, recipe, camera)


def regions_in_view(T_camera_marker: Array, recipe: Recipe, camera: CameraModel) -> tuple[SearchRegion, SearchRegion]:
    """The two search regions of a marker at `T_camera_marker` (measured in this image, or in an
    earlier one and carried over), projected into this camera."""
    width, height = recipe.pins.search_region_mm
    regions = []
    for side in SIDES:
        cx, cy, cz = side * recipe.pins.a_mm, -recipe.pins.b_mm, recipe.pins.height_mm
        local = np.array(
            [
                [cx - width / 2, cy + height / 2, cz],
                [cx + width / 2, cy + height / 2, cz],
                [cx + width / 2, cy - height / 2, cz],
                [cx - width / 2, cy - height / 2, cz],
            ]
        )
        corners = apply_transform(T_camera_marker, local)
        center = apply_transform(T_camera_marker, np.array([cx, cy, cz]))
        regions.append(SearchRegion(side, center, corners, camera.project(corners)))
    return regions[0], regions[1]


def _in_marker_frame(marker: MarkerDetection, point: Array) -> Array:
    return apply_transform(invert_transform(marker.T_camera_marker), point)


def spot_distance(local: Array, recipe: Recipe, side: int, tol: AssignmentTolerances) -> float | None:
    """In-plane distance of a pin top (marker frame) from its predicted spot, or None when it cannot be
    this wicket's pin at `side`: outside its search region, off the pins' height, or too far from the spot."""
    if abs(local[2] - recipe.pins.height_mm) > tol.height_mm:
        return None  # a lower layer seen through a gap, or something standing on the wicket
    width, height = recipe.pins.search_region_mm
    dx, dy = local[0] - side * recipe.pins.a_mm, local[1] + recipe.pins.b_mm
    distance = float(np.hypot(dx, dy))
    if abs(dx) > width / 2 or abs(dy) > height / 2 or distance > tol.spot_mm:
        return None
    return distance


def spaced(top_a: Array, top_b: Array, recipe: Recipe, tol: AssignmentTolerances) -> bool:
    """Whether two pin tops (one frame) stand the recipe's spacing apart."""
    return abs(float(np.linalg.norm(top_a - top_b)) - recipe.pin_spacing_mm) <= tol.spacing_mm


def assign_predicted(
    pins: list[PinMeasurement],
    hiding: list[Array],
    T_camera_marker: Array,
    side: int,
    partner_mm: Array,
    recipe: Recipe,
    camera: CameraModel,
    tolerances: AssignmentTolerances | None = None,
) -> int | str | None:
    """A pin that the marker's frame predicted, found in a later image (a close-up) by the rule of
    `find_wickets`: of all the heads measured there (`pins`; `hiding`: the outlines of what could hide
    one), the index of the one that fits the wicket at `side` (region, height, spot, spacing to the
    `partner_mm`'s top), with the marker at `T_camera_marker` and all in this camera's frame; None if
    none fits; the reason if two fit or a dark region near the spot could hide the own pin."""
    tol = tolerances or AssignmentTolerances()
    to_marker = invert_transform(T_camera_marker)
    fitting = [
        index
        for index, pin in enumerate(pins)
        if spot_distance(apply_transform(to_marker, pin.top_center_mm), recipe, side, tol) is not None
        and spaced(pin.top_center_mm, partner_mm, recipe, tol)
    ]
    if not fitting:
        return None
    region = regions_in_view(T_camera_marker, recipe, camera)[SIDES.index(side)]
    if _could_hide(region, hiding, recipe, camera, tol):
        return _hiding_reason([region])
    return AMBIGUOUS_CANDIDATES if len(fitting) > 1 else fitting[0]


def _could_hide(
    region: SearchRegion, hiding: list[Array], recipe: Recipe, camera: CameraModel, tol: AssignmentTolerances
) -> bool:
    """Whether some dark region reaches where the wicket's own head could be: within the spot
    tolerance, plus a head's radius, of the predicted spot, and inside the search region."""
    spot = camera.project(region.center_mm)[0]
    reach = (tol.spot_mm + recipe.pin.top_diameter_mm / 2) * camera.focal_px / float(region.center_mm[2])
    for outline in hiding:
        near = outline[np.linalg.norm(outline - spot, axis=1) <= reach]
        if len(near) and region.contains_any_px(near):
            return True
    return False


def _side_names(regions: list[SearchRegion]) -> str:
    return " and ".join("+a" if r.side > 0 else "-a" for r in regions)


def _hiding_reason(regions: list[SearchRegion]) -> str:
    return f"ambiguous: a dark region in the {_side_names(regions)} region could hide the wicket's own pin"


def _region_in_image(region: SearchRegion, camera: CameraModel) -> bool:
    u, v = camera.project(region.center_mm)[0]
    return 0 <= u < camera.width and 0 <= v < camera.height


def find_wickets(
    image: np.ndarray, camera: CameraModel, recipes: RecipeBook, tolerances: AssignmentTolerances | None = None
) -> WicketSearch:
    tol = tolerances or AssignmentTolerances()
    image = check_image(image, camera)
    markers = tuple(detect_markers(image, camera, recipes))
    known = {index: marker.recipe for index, marker in enumerate(markers) if marker.recipe is not None}
    regions = {index: search_regions(markers[index], recipe, camera) for index, recipe in known.items()}
    if not markers:
        return WicketSearch((), (), markers, regions)
    depths = [m.center_mm[2] for m in markers]
    spec = next(iter(known.values())).pin if known else None
    blobs, hiding = (
        find_candidates(image, expected_diameter_px(camera, spec, (min(depths) * 0.7, max(depths) * 1.3)))
        if spec
        else ([], [])
    )
    # Measure only blobs inside some region, each once.
    measured: dict[int, PinMeasurement] = {}
    for b_index, blob in enumerate(blobs):
        if spec is not None and any(r.contains_px(blob.ellipse.center) for pair in regions.values() for r in pair):
            # Only the heads' positions decide the assignment, and the close-ups measure the axes.
            pin = measure_blob(image, camera, blob, spec, axis_needed=False)
            if pin is not None:
                measured[b_index] = pin
            else:
                hiding.append(np.array([blob.ellipse.center]))  # a dark blob that is no measurable head
    # Candidates per (marker, side) that pass the 3D checks.
    candidates: dict[tuple[int, int], list[tuple[float, int]]] = {}
    for index, pair in regions.items():
        marker = markers[index]
        for region in pair:
            found = []
            for b_index, pin in measured.items():
                if region.contains_px(pin.pixel):
                    distance = spot_distance(
                        _in_marker_frame(marker, pin.top_center_mm), known[index], region.side, tol
                    )
                    if distance is not None:
                        found.append((distance, b_index))
            candidates[(index, region.side)] = sorted(found)
    choices: dict[int, tuple[int, int]] = {}
    incomplete: list[IncompleteWicket] = []
    for index, marker in enumerate(markers):
        if marker.recipe is None:
            incomplete.append(
                IncompleteWicket(marker, f"marker {marker.dictionary} id {marker.marker_id} names no known recipe")
            )
            continue
        recipe = marker.recipe
        plus, minus = candidates[(index, +1)], candidates[(index, -1)]
        missing = [region for region, found in zip(regions[index], (plus, minus), strict=True) if not found]
        if missing:
            where = "inside the image" if _region_in_image(missing[0], camera) else "outside the image"
            single = measured[plus[0][1]] if plus else None, measured[minus[0][1]] if minus else None
            incomplete.append(
                IncompleteWicket(marker, f"no pin found in the {_side_names(missing)} region ({where})", single)
            )
            continue
        obscured = [region for region in regions[index] if _could_hide(region, hiding, recipe, camera, tol)]
        if obscured:
            incomplete.append(IncompleteWicket(marker, _hiding_reason(obscured)))
            continue
        pairs = [
            (ia, ib)
            for (_, ia), (_, ib) in itertools.product(plus, minus)
            if ia != ib and spaced(measured[ia].top_center_mm, measured[ib].top_center_mm, recipe, tol)
        ]
        if not pairs:
            incomplete.append(IncompleteWicket(marker, "the pins found are not the recipe's spacing apart"))
            continue
        if len({ia for ia, _ in pairs}) > 1 or len({ib for _, ib in pairs}) > 1:
            # Two heads in one region that both pass the 3D checks: which is the wicket's own is
            # not for the nearer one to decide (a neighbour's can stand nearer the spot).
            incomplete.append(IncompleteWicket(marker, AMBIGUOUS_CANDIDATES))
            continue
        choices[index] = pairs[0]
    # A pin claimed by two wickets goes to neither: which wicket it stands on is not for the fit to say.
    claims: dict[int, list[int]] = {}
    for index, (ia, ib) in choices.items():
        claims.setdefault(ia, []).append(index)
        claims.setdefault(ib, []).append(index)
    rejected = {index for owners in claims.values() if len(owners) > 1 for index in owners}
    wickets = []
    for index, (ia, ib) in choices.items():
        marker = markers[index]
        if index in rejected:
            incomplete.append(
                IncompleteWicket(marker, "ambiguous: a pin in its region belongs to a neighbouring wicket as well")
            )
            continue
        pa, pb = measured[ia], measured[ib]
        grip = common_grip(pa.grip_point_mm, pa.axis, pb.grip_point_mm, pb.axis)
        wickets.append(Wicket(known[index], marker, (pa, pb), grip))
    return WicketSearch(tuple(wickets), tuple(incomplete), markers, regions)
