"""The overview's shot plan: any marker anywhere on the pallet lies wholly inside one shot, on the twin's
pallet rendered too (a marker on the strip between the old four quarter shots is found)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from cell.captures import CaptureStation, Shot
from cell.config import CellConfig, load_cell
from cell.overview import OverviewSearch
from cell.shots import MARGIN_MM, footprint, plan_overview
from cell.zones import NoLine, PalletZone
from simulators.scene.render import Renderer
from simulators.scene.world import Disturbance, Pallet, place_wicket
from vision.camera import CameraModel
from vision.config import load_camera
from vision.geometry import Array, look_at, make_transform, rot_z

ROOT = Path(__file__).resolve().parents[1]
TWIN = ROOT / "config" / "cell-twin.yaml"
MARKER_MM = 30.0  # the side of every shipped recipe's marker
STRIP_X_MM = 565.0  # the twin's pallet is 1130 mm long: the old quarter shots, 556 mm wide, missed 9 mm about here
LAYER_TOP_MM = 80.0


def quarters(inner_mm: tuple[float, float]) -> list[tuple[float, float]]:
    """Where the overview's four shots stood before they were planned: over the centre of each quarter."""
    x, y = inner_mm
    return [(x / 4, y / 4), (3 * x / 4, y / 4), (x / 4, 3 * y / 4), (3 * x / 4, 3 * y / 4)]


def blind(
    centres: Sequence[tuple[float, float]], sees: tuple[float, float, float, float], inner_mm: tuple[float, float]
) -> Array:
    """The points of a 2 mm grid over the inner area where a marker lies in no shot wholly and 5 mm
    (half the margin) off its edges: the marker there is its bounding box at the worst rotation, a square
    as wide as its diagonal, pushed inside the walls where it would stand over them."""
    side = math.sqrt(2.0) * MARKER_MM
    keep = MARGIN_MM / 2
    xs, ys = np.meshgrid(np.arange(0.0, inner_mm[0] + 1e-9, 2.0), np.arange(0.0, inner_mm[1] + 1e-9, 2.0))
    points = np.column_stack([xs.ravel(), ys.ravel()])
    low = np.clip(points - side / 2, 0.0, np.asarray(inner_mm) - side)  # the box's near corner
    x0, x1, y0, y1 = sees
    inside = np.zeros(len(points), dtype=bool)
    for cx, cy in centres:
        inside |= (
            (low[:, 0] - keep >= cx + x0)
            & (low[:, 0] + side + keep <= cx + x1)
            & (low[:, 1] - keep >= cy + y0)
            & (low[:, 1] + side + keep <= cy + y1)
        )
    return points[~inside]


@pytest.fixture(scope="module")
def twin() -> CellConfig:
    return load_cell(TWIN)


def test_a_footprint_is_what_the_camera_sees_of_the_plane_and_no_more(wide_camera: CameraModel) -> None:
    x0, x1, y0, y1 = footprint(wide_camera, 650.0)
    view = look_at([0.0, 0.0, 650.0], [0.0, 0.0, 0.0])
    image = np.array(wide_camera.image_size) - 1.0

    def in_image(points: Array) -> Array:
        in_camera = (np.column_stack([points, np.zeros(len(points))]) - view[:3, 3]) @ view[:3, :3]
        pixels = wide_camera.project(in_camera)
        return np.all((pixels >= -1e-6) & (pixels <= image + 1e-6), axis=1)

    across, along = np.linspace(x0, x1, 400), np.linspace(y0, y1, 300)
    sides = {  # each side of the footprint, and the way out of it
        (-1.0, 0.0): np.column_stack([np.full(300, x0), along]),
        (1.0, 0.0): np.column_stack([np.full(300, x1), along]),
        (0.0, -1.0): np.column_stack([across, np.full(400, y0)]),
        (0.0, 1.0): np.column_stack([across, np.full(400, y1)]),
    }
    for out, side in sides.items():
        assert np.all(in_image(side))
        assert not np.all(in_image(side + np.asarray(out)))  # a millimetre farther out leaves the image
    assert 550.0 < x1 - x0 < 560.0 and 410.0 < y1 - y0 < 420.0  # the 8 mm lens's 556 x 415 mm from 650 mm


def test_on_the_twin_any_marker_anywhere_lies_wholly_inside_a_planned_shot_and_did_not_in_the_quarters(
    twin: CellConfig,
) -> None:
    plan = twin.overview_plan
    inner = twin.file.pallet.inner_mm
    assert plan.covers and plan.grid == (3, 2) and len(plan.centres_mm) == 6
    assert max(r.marker.size_mm for r in twin.recipes.recipes) == MARKER_MM
    assert plan.overlap_mm >= plan.needed_mm == pytest.approx(math.sqrt(2.0) * MARKER_MM + MARGIN_MM)
    assert len(blind(plan.centres_mm, plan.footprint_mm, inner)) == 0
    old = blind(quarters(inner), plan.footprint_mm, inner)
    assert len(old) > 0 and np.any(np.abs(old[:, 0] - STRIP_X_MM) < 5.0)  # the strip between the quarters
    assert all(0.0 <= x <= inner[0] and 0.0 <= y <= inner[1] for x, y in plan.centres_mm)  # over the pallet


@pytest.mark.parametrize(
    ("camera", "distance_mm", "grid"),
    [
        ("camera-8mm.yaml", 720.0, (2, 2)),  # four shots where four cover
        ("camera-8mm.yaml", 500.0, (3, 3)),
        ("camera-12mm.yaml", 650.0, (4, 4)),
        ("camera-12mm.yaml", 150.0, None),  # ever more shots, never a gap
    ],
)
def test_the_plan_leaves_no_gap_with_the_fewest_shots(camera: str, distance_mm: float, grid) -> None:
    model = load_camera(ROOT / "config" / camera)
    inner = (1130.0, 730.0)
    plan = plan_overview(model, distance_mm, inner, MARKER_MM)
    assert plan.covers and len(blind(plan.centres_mm, plan.footprint_mm, inner)) == 0
    assert grid is None or plan.grid == grid
    for count, width, length in zip(plan.grid, plan.size_mm, inner, strict=True):  # one shot fewer: a gap
        assert count * width - (count - 1) * plan.needed_mm >= length + MARGIN_MM
        assert count == 1 or (count - 1) * width - (count - 2) * plan.needed_mm < length + MARGIN_MM


def test_a_camera_whose_shot_is_narrower_than_the_needed_overlap_has_no_plan(wide_camera: CameraModel) -> None:
    plan = plan_overview(wide_camera, 60.0, (1130.0, 730.0), MARKER_MM)  # a shot sees 51 x 38 mm
    assert not plan.covers and plan.centres_mm == ()
    assert min(plan.size_mm) <= plan.needed_mm


class RenderedStation(CaptureStation):
    """Captures rendered by the twin's renderer exactly from the asked pose: no arm, no light."""

    def __init__(self, config: CellConfig, renderer: Renderer, pallet: Pallet) -> None:
        self.config = config
        self.renderer = renderer
        self.pallet = pallet
        self.shots: list[Shot] = []
        self.keep = self.shots.append
        self.captures = 0
        self.vision_s = 0.0

    def shoot(self, T_pallet_camera: Array) -> tuple[np.ndarray, Array]:
        self.captures += 1
        return self.renderer.render(self.pallet, T_pallet_camera, seed=self.captures).image, T_pallet_camera


def strip_pallet(config: CellConfig) -> Pallet:
    """Three s1-mini wickets of one layer whose markers lie on the strip, their pins across it."""
    recipe = config.recipes.by_name("s1-mini")
    rng = np.random.default_rng(7)
    calm = Disturbance(pin_offset_max_mm=3.0, tilt_sd_deg=3.0, tilt_tail_fraction=0.0)
    wickets = tuple(
        place_wicket(i, 0, recipe, make_transform(rot_z(math.pi / 2), [STRIP_X_MM, y, LAYER_TOP_MM]), rng, calm)
        for i, y in enumerate((130.0, 365.0, 600.0))
    )
    return Pallet(wickets, LAYER_TOP_MM, seed=7)


def test_the_overview_finds_the_wickets_whose_markers_lie_on_the_old_blind_strip(
    twin: CellConfig, wide_renderer: Renderer
) -> None:
    pallet = strip_pallet(twin)
    station = RenderedStation(twin, wide_renderer, pallet)
    overview = OverviewSearch(twin, station, PalletZone(NoLine())).overview(LAYER_TOP_MM)
    assert overview.skipped == [] and len(overview.found) == len(pallet.wickets)
    for wicket in pallet.wickets:
        found = min(overview.found, key=lambda f: float(np.linalg.norm(f.marker_mm - wicket.marker_center)))
        assert np.linalg.norm(found.marker_mm - wicket.marker_center) < 5.0 and found.recipe.name == "s1-mini"
    assert [shot.name for shot in station.shots] == [f"overview-{k}" for k in range(1, 7)]  # none re-shot


def test_a_marker_the_outer_shots_put_outside_the_walls_or_under_the_floor_is_no_wicket_of_the_pallet(
    twin: CellConfig, wide_renderer: Renderer
) -> None:
    """bench cell's seeds 1011 and 1019 saw such misreads in the outer shots, at (1554, 668, -2201) and
    (394, 86, -452) mm: each was reported a wicket of no known type left on the pallet."""
    search = OverviewSearch(twin, RenderedStation(twin, wide_renderer, strip_pallet(twin)), PalletZone(NoLine()))
    x, y = twin.file.pallet.inner_mm
    for misread in ([1554.0, 668.0, -2201.0], [394.0, 86.0, -452.0], [x + 80.0, y / 2, 80.0], [x / 2, -80.0, 80.0]):
        assert not search._on_the_pallet(np.array(misread)), misread
    for marker in ([STRIP_X_MM, 130.0, LAYER_TOP_MM], [5.0, y - 5.0, 40.0], [x + 20.0, -20.0, 300.0]):
        assert search._on_the_pallet(np.array(marker)), marker
