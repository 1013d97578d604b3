"""The overview: the planned shots over the pallet from the first capture distance find the wickets of the layer
and estimate their pins, merged in the pallet frame (a wicket seen in two shots is one); a wicket no
shot completed gets a shot of its own, as the policies allow. The policies of cell.yaml decide what a
pin not found and a marker naming no recipe lead to: a re-shoot, a skipped wicket (its reason
recorded), or an error that holds the cell.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import structlog

from cell.captures import CaptureStation, Shot, ShotKind
from cell.config import CellConfig, MarkerUnreadablePolicy, PinNotFoundPolicy
from cell.results import SAME_WICKET_MM, PickResult, skipped
from cell.zones import PalletZone
from vision.annotate import draw_search
from vision.camera import CameraModel
from vision.errors import MarkerUnreadable, PinNotFound
from vision.geometry import Array, apply_transform, look_at
from vision.recipes import Recipe
from vision.wickets import IncompleteWicket, find_wickets, search_regions

log = structlog.get_logger("cell.overview")


@dataclass(frozen=True)
class Found:
    """A wicket found from the first capture distance, in the pallet frame."""

    recipe: Recipe
    marker_mm: Array
    pin_tops_mm: tuple[Array, Array]  # at +a, at -a
    shot: str  # the name of the capture that found it
    T_pallet_marker: Array  # the marker's pose in that shot: the frame a predicted pin is assigned in
    predicted: tuple[bool, bool] = (False, False)  # which tops the marker's frame put (outside the shot), not measured

    def prediction(self, index: int) -> Prediction | None:
        """What the close-up of pin `index` (0: at +a) assigns it by, if the marker's frame predicted it."""
        if not self.predicted[index]:
            return None
        return Prediction(self.T_pallet_marker, 1 - 2 * index, self.pin_tops_mm[1 - index])


@dataclass(frozen=True)
class Prediction:
    """A pin outside the overview's shot, where its marker's frame put it: its close-up assigns it by the
    overview's rule, in the marker's frame as that shot measured it."""

    T_pallet_marker: Array
    side: int  # +1: the pin at +a, -1: at -a
    partner_mm: Array  # the other pin's top, pallet frame (measured in the overview, or predicted too)


@dataclass(frozen=True)
class Overview:
    """What one pass of shots over the pallet found: the wickets to pick, and those it could not complete."""

    found: list[Found]
    skipped: list[PickResult]
    surface_z_mm: float | None  # the topmost marker seen: the layer the next pass shoots from above


def reshoots(config: CellConfig) -> int:
    """How many more shots a pin not found gets, by the policy."""
    policy = config.file.policies.pin_not_found
    return config.file.iterations.reshoots if policy == PinNotFoundPolicy.RESHOOT_THEN_SKIP else 0


PIN_NOT_FOUND = "a pin was not found"  # how a skip for a pin not seen reads: a neighbour may have hidden it


def pin_not_found(config: CellConfig, marker: Array, why: str) -> str:
    """The policy's answer to a pin not found: the reason the wicket is skipped, or PinNotFound to hold."""
    if config.file.policies.pin_not_found == PinNotFoundPolicy.HOLD:
        raise PinNotFound(f"wicket at {np.round(marker).tolist()} mm: {PIN_NOT_FOUND} {why}")
    return f"{PIN_NOT_FOUND} {why}"


def _unreadable(config: CellConfig, marker: Array, reason: str) -> str:
    if config.file.policies.marker_unreadable == MarkerUnreadablePolicy.HOLD:
        raise MarkerUnreadable(f"marker at {np.round(marker).tolist()} mm: {reason}")
    return reason


def near(markers: list[Array], marker: Array) -> bool:
    """Whether `marker` is one of `markers` seen again (pallet frame)."""
    return any(np.linalg.norm(marker - m) < SAME_WICKET_MM for m in markers)


# A wicket whose marker is this near one taken off (across) may have had a pin hidden by its bags or
# standing over it: the longest type's pins stand 640 mm apart, its bags a little beyond them.
NEIGHBOUR_MM = 800.0


OFF_THE_PALLET_MM = 50.0  # a marker this far outside the walls or under the floor is no wicket of the pallet


class Settled:
    """The wickets skipped on a pallet, by their markers: the overview leaves them alone, except that one
    skipped for a pin not seen is looked at again once a neighbour has been taken off (each delivery
    frees it once, so the passes stay bounded by the wickets on the pallet)."""

    def __init__(self, markers_mm: list[Array] | None = None) -> None:
        self.markers_mm: list[Array] = list(markers_mm or [])
        self._hidden: list[Array] = []  # those skipped for a pin not seen

    def skipped(self, marker_mm: Array, reason: str) -> None:
        self.markers_mm.append(marker_mm)
        if reason.startswith(PIN_NOT_FOUND):
            self._hidden.append(marker_mm)

    def delivered(self, marker_mm: Array) -> int:
        """A wicket taken off here: how many skipped near it are to be looked at again."""
        again = [m for m in self._hidden if np.linalg.norm(m[:2] - marker_mm[:2]) < NEIGHBOUR_MM]
        self._hidden = [m for m in self._hidden if not any(m is a for a in again)]
        self.markers_mm = [m for m in self.markers_mm if not any(m is a for a in again)]
        return len(again)


class OverviewSearch:
    def __init__(self, config: CellConfig, station: CaptureStation, pallet_zone: PalletZone) -> None:
        self.config = config
        self.station = station
        self.pallet_zone = pallet_zone
        f = config.file
        self.reference_key = (f.reference_marker.dictionary, f.reference_marker.id)
        self.plan = config.overview_plan

    def overview(self, surface_z_mm: float, settled: list[Array] | None = None) -> Overview:
        """The plan's shots (cell/shots.py: a grid over the pallet whose neighbours overlap by a marker and
        a margin), from the first capture distance above `surface_z_mm` (the top of the layer being
        worked); then, by the policies, a shot centred on each marker whose wicket no shot completed, and
        the markers that name no recipe. Markers near one in `settled` (wickets already skipped) are left
        alone."""
        height = surface_z_mm + self.config.file.capture.first_distance_mm
        found: list[Found] = []
        incomplete: list[tuple[Array, str, Recipe | None, str]] = []  # marker, why, recipe, the shot
        seen: list[Array] = []  # every marker of a wicket, pallet frame
        self.pallet_zone.enter()
        for shot, (cx, cy) in enumerate(self.plan.centres_mm):
            view = look_at([cx, cy, height], [cx, cy, 0.0])
            self._search(view, f"{ShotKind.OVERVIEW}-{shot + 1}", found, incomplete, seen)
        left: list[PickResult] = []
        for index, (marker, reason, recipe, shot_name) in enumerate(incomplete):
            if near([f.marker_mm for f in found] + (settled or []), marker):
                continue
            if recipe is None:
                left.append(_skipped("", _unreadable(self.config, marker, reason), marker, shot_name))
                continue
            for reshoot in range(reshoots(self.config)):
                over = marker + [0.0, 0.0, self.config.file.capture.first_distance_mm]
                shot_name = f"{ShotKind.OVERVIEW}-reshoot{index + 1}-{reshoot + 1}"
                self._search(look_at(over, marker), shot_name, found, [], [], marker)
                if near([f.marker_mm for f in found], marker):
                    break
            else:
                why = pin_not_found(self.config, marker, f"in the overview: {reason}")
                left.append(_skipped(recipe.name, why, marker, shot_name))
        self.pallet_zone.leave()  # the shots are taken above the transit height
        log.info("overview_done", wickets=len(found), skipped=len(left), captures=self.station.captures)
        surface = max((float(m[2]) for m in seen), default=None)
        to_pick = [f for f in found if not near(settled or [], f.marker_mm)]
        return Overview(sorted(to_pick, key=lambda f: -f.marker_mm[2]), left, surface)  # topmost first

    def _on_the_pallet(self, marker_mm: Array) -> bool:
        """Whether a marker the shot puts here can be a wicket's on this pallet: within the walls (give or
        take the first distance's error) and above the floor. The outer shots see past the walls, and a
        square misread far off in a corner of the image comes out metres away, under the floor."""
        x, y = self.config.file.pallet.inner_mm
        return bool(
            -OFF_THE_PALLET_MM <= marker_mm[0] <= x + OFF_THE_PALLET_MM
            and -OFF_THE_PALLET_MM <= marker_mm[1] <= y + OFF_THE_PALLET_MM
            and marker_mm[2] >= -OFF_THE_PALLET_MM
        )

    def _search(
        self,
        T_pallet_camera: Array,
        name: str,
        found: list[Found],
        incomplete: list[tuple[Array, str, Recipe | None, str]],
        seen: list[Array],
        wanted: Array | None = None,
    ) -> None:
        """One shot: its complete wickets added to `found` (each once), the others to `incomplete`. The
        shot failed if a marker named no recipe, or (a re-shoot) the `wanted` wicket is still not complete."""
        image, T_pallet_camera = self.station.shoot(T_pallet_camera)
        search = self.station.timed(lambda: find_wickets(image, self.config.camera, self.config.recipes))
        off = {
            id(m): m for m in search.markers if not self._on_the_pallet(apply_transform(T_pallet_camera, m.center_mm))
        }
        if off:
            log.info("markers_off_the_pallet", shot=name, ids=[m.marker_id for m in off.values()])
        for wicket in search.wickets:
            marker = apply_transform(T_pallet_camera, wicket.marker.center_mm)
            if id(wicket.marker) in off:
                continue
            if not near([f.marker_mm for f in found], marker):
                plus, minus = (apply_transform(T_pallet_camera, p.top_center_mm) for p in wicket.pins)
                found.append(
                    Found(wicket.recipe, marker, (plus, minus), name, T_pallet_camera @ wicket.marker.T_camera_marker)
                )
        for item in search.incomplete:
            marker = apply_transform(T_pallet_camera, item.marker.center_mm)
            if (
                (item.marker.dictionary, item.marker.marker_id) == self.reference_key
                or id(item.marker) in off
                or near([f.marker_mm for f in found], marker)
            ):
                continue
            beyond = beyond_the_image(item, self.config.camera, T_pallet_camera, name)
            if beyond is not None:  # the close-ups find the pins outside this shot
                found.append(beyond)
            elif not near([m for m, _, _, _ in incomplete], marker):
                incomplete.append((marker, item.reason, item.marker.recipe, name))
        seen.extend(
            apply_transform(T_pallet_camera, m.center_mm)
            for m in search.markers
            if (m.dictionary, m.marker_id) != self.reference_key and id(m) not in off
        )
        failed = any(item.marker.recipe is None and id(item.marker) not in off for item in search.incomplete) or (
            wanted is not None and not near([f.marker_mm for f in found], wanted)
        )
        self.station.report(
            Shot(
                name,
                T_pallet_camera,
                f"{len(search.wickets)} wickets, {len(search.incomplete)} incomplete",
                failed,
                lambda: draw_search(image, self.config.camera, search),
            )
        )


def beyond_the_image(item: IncompleteWicket, camera: CameraModel, T_pallet_camera: Array, shot: str) -> Found | None:
    """A wicket whose missing pins lie outside the image of `shot` (taken from `T_pallet_camera`): its
    measured pins and, for the others, where the marker's frame puts them (the close-ups assign them by
    the same rule as the overview, vision/wickets.py `assign_predicted`); None if a pin is missing in view."""
    recipe = item.marker.recipe
    if recipe is None:
        return None
    tops, predicted = [], []
    for region, pin in zip(search_regions(item.marker, recipe, camera), item.pins, strict=True):
        u, v = camera.project(region.center_mm)[0]
        if pin is not None:
            tops.append(pin.top_center_mm)
        elif not (0 <= u < camera.width and 0 <= v < camera.height):
            tops.append(region.center_mm)
        else:
            return None
        predicted.append(pin is None)
    plus, minus = (apply_transform(T_pallet_camera, t) for t in tops)
    marker = apply_transform(T_pallet_camera, item.marker.center_mm)
    T_pallet_marker = T_pallet_camera @ item.marker.T_camera_marker
    return Found(recipe, marker, (plus, minus), shot, T_pallet_marker, (predicted[0], predicted[1]))


def _skipped(recipe: str, why: str, marker: Array, shot: str) -> PickResult:
    """A wicket skipped from the overview, without a move of its own; `shot`: the last that looked at it."""
    return PickResult(recipe, skipped(why), 0, marker_mm=marker.tolist(), ended_s=time.monotonic(), last_shot=shot)
