"""The vision against the simulator's exact truth: close-ups, overviews, and pin assignment."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from simulators.bench.scenes import top_layer_wickets, with_pin_tilt
from simulators.scene.lenses import CLOSE_OPTICS, FIRST_DISTANCE_MM
from simulators.scene.render import APPEARANCES, HEAD_ALBEDO, SHAFT_ALBEDO, Appearance, Renderer, _intersect_pin
from simulators.scene.views import view_over
from simulators.scene.world import generate_pallet, make_pin
from vision.conic import Ellipse
from vision.errors import VisionError
from vision.geometry import unit
from vision.images import check_image
from vision.pins import Blob, expected_diameter_px, find_blobs, measure_blob, measure_pins
from vision.wickets import find_wickets


def test_render_is_deterministic(close_renderer, book) -> None:
    pallet = generate_pallet([book.by_name("s4-medium")], seed=3, layers=1)
    view = view_over(pallet.wickets[0].pins[0].top_center, 300.0)
    a = close_renderer.render(pallet, view, seed=5)
    b = close_renderer.render(pallet, view, seed=5)
    c = close_renderer.render(pallet, view, seed=6)
    assert np.array_equal(a.image, b.image)
    assert not np.array_equal(a.image, c.image)
    pin = a.truth["wickets"][0]["pins"][0]
    assert pin["in_image"] and np.allclose(pin["pixel"], [800.0, 600.0], atol=0.5)
    assert pin["top_center_mm"][2] == pytest.approx(300.0)


def _close_up_of_a_tilted_pin(
    renderer: Renderer, camera, recipe, pallet_seed: int, tilt_deg: float, azimuth_rad: float, view, render_seed: int
) -> tuple:
    """The best pin measured in a close-up of the first wicket's +a pin tilted so, and that pin's truth;
    `view`: the camera's distance (mm) over the pin and its offset (mm)."""
    pallet = with_pin_tilt(generate_pallet([recipe], seed=pallet_seed, layers=1), 0, +1, tilt_deg, azimuth_rad)
    distance_mm, offset = view
    result = renderer.render(pallet, view_over(pallet.wickets[0].pins[0].top_center, distance_mm, offset), render_seed)
    measured = measure_pins(result.image, camera, recipe.pin)
    return (measured[0] if measured else None), result.truth["wickets"][0]["pins"][0]


@pytest.mark.parametrize(
    ("tilt_deg", "offset"),
    [
        (12.0, (-14.0, 9.0)),
        (30.0, (0.0, 0.0)),
        (45.0, (15.0, -12.0)),
        (60.0, (-18.0, 10.0)),
        (75.0, (8.0, 16.0)),
        (80.0, (-10.0, -8.0)),
    ],
)
def test_close_up_measurement_matches_truth(close_renderer, close_camera, book, tilt_deg, offset) -> None:
    recipe = book.by_name("s4-medium")
    view = (290.0, (offset[0], offset[1], 0.0))
    best, truth = _close_up_of_a_tilted_pin(
        close_renderer, close_camera, recipe, 11, tilt_deg, 1.0 + tilt_deg / 20, view, 1
    )
    assert best is not None, "no pin found"
    assert np.linalg.norm(best.top_center_mm - truth["top_center_mm"]) < 0.4
    assert np.linalg.norm(best.grip_point_mm - truth["grip_point_mm"]) < 0.6
    assert abs(best.theta_deg - truth["theta_deg"]) < 1.0
    assert np.allclose(best.ellipse_px.center, truth["ellipse_px"]["center"], atol=0.5)
    assert abs(best.ellipse_px.axes[0] - truth["ellipse_px"]["axes"][0]) < 1.0


def test_the_default_appearance_shades_the_pin_as_the_twins_ring_light_always_did(book) -> None:
    """Every figure of docs/benchmarks.md was measured on the twin's own look: under the ring light each
    of the pin's surfaces returns its albedo times 0.25 + 0.75 |cos| of the ray on its normal (the head's
    faces, its rim 1.3 times as bright, the white shaft), and the default appearance still does."""
    assert Appearance() == APPEARANCES["twin"]
    pin = make_pin(book.by_name("s4-medium"), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    r, rs = pin.top_diameter_mm / 2, pin.shaft_diameter_mm / 2
    origins = [np.array([-8.0, 21.0, 100.0]), np.array([50.0, 0.0, -1.0]), np.array([50.0, 0.0, -20.0])]
    directions = [unit([0.1, -0.2, -1.0]), unit([-1.0, 0.1, 0.0]), unit([-1.0, 0.05, 0.0])]
    surfaces = [(None, HEAD_ALBEDO), (r, HEAD_ALBEDO * 1.3), (rs, SHAFT_ALBEDO)]  # face, rim, shaft
    for o, d, (radius, albedo) in zip(origins, directions, surfaces, strict=True):
        t, shade = _intersect_pin(o, d[None, :].astype(np.float32), pin, Appearance(), None)
        assert np.isfinite(t[0])
        hit = o + float(t[0]) * d
        normal = np.array([0.0, 0.0, 1.0]) if radius is None else np.array([hit[0], hit[1], 0.0]) / radius
        assert shade[0] == pytest.approx(albedo * (0.25 + 0.75 * abs(float(normal @ d))), rel=1e-5)


def test_every_appearance_changes_what_it_names(close_camera, close_renderer, book) -> None:
    """Each appearance other than the twin's alters the pin or the bag, and only its own seeded way."""
    pallet = with_pin_tilt(generate_pallet([book.by_name("s4-medium")], seed=14, layers=1), 0, +1, 75.0, 2.0)
    view = view_over(pallet.wickets[0].pins[0].top_center, 300.0)
    twin = close_renderer.render(pallet, view, seed=1).image
    for name, appearance in APPEARANCES.items():
        renderer = Renderer(close_camera, CLOSE_OPTICS, appearance=appearance)
        image = renderer.render(pallet, view, seed=1).image
        assert np.array_equal(image, renderer.render(pallet, view, seed=1).image), name
        assert np.array_equal(image, twin) == (name == "twin"), name


STEEP_TILTS_DEG = (50.0, 60.0, 70.0, 80.0)


@pytest.mark.parametrize("appearance", list(APPEARANCES))
@pytest.mark.parametrize("tilt_deg", STEEP_TILTS_DEG)
def test_a_steep_pin_is_measured_in_every_appearance(close_camera, book, appearance, tilt_deg) -> None:
    """Pins at 50-80 deg in other looks than the twin's (rim, shaft, bag and lamp): found, and where they are."""
    recipe = book.by_name("s4-medium")
    view = (310.0, (12.0 * math.cos(tilt_deg), 12.0 * math.sin(tilt_deg), 0.0))
    renderer = Renderer(close_camera, CLOSE_OPTICS, appearance=APPEARANCES[appearance])
    best, truth = _close_up_of_a_tilted_pin(renderer, close_camera, recipe, 16, tilt_deg, 0.3 + tilt_deg / 17, view, 4)
    assert best is not None, "the steep pin was refused"
    assert np.linalg.norm(best.top_center_mm - truth["top_center_mm"]) < 0.5
    assert np.linalg.norm(best.grip_point_mm - truth["grip_point_mm"]) < 0.7
    assert abs(best.theta_deg - truth["theta_deg"]) < 1.0


def test_a_glossy_heads_face_alone_gives_no_wrong_pin(close_camera, book) -> None:
    """A steep glossy head's rim shines, and its dark face alone is an ellipse too: a smaller head farther
    away, tilted either way, explains that face's outline alike. Seeded with it, the measurement is
    refused, or right; never a pin somewhere else, also where only the head's position is wanted (the two
    poses do not put the head's middle in one place)."""
    recipe = book.by_name("s4-medium")
    pallet = with_pin_tilt(generate_pallet([recipe], seed=100, layers=1), 0, +1, 80.0, azimuth_rad=4.4767)
    pin = pallet.wickets[0].pins[0]
    renderer = Renderer(close_camera, CLOSE_OPTICS, appearance=APPEARANCES["glossy-head"])
    result = renderer.render(pallet, view_over(pin.top_center, 288.66, (-15.65, 18.45, 0.0)), seed=0)
    truth = result.truth["wickets"][0]["pins"][0]
    blob = Blob(Ellipse((952.38, 779.49), (174.30, 21.43), 13.14))  # what most of the dark face's outline follows
    for axis_needed in (True, False):
        measured = measure_blob(result.image, close_camera, blob, recipe.pin, axis_needed)
        assert measured is None or np.linalg.norm(measured.top_center_mm - truth["top_center_mm"]) < 0.5


@pytest.mark.parametrize(("tilt_deg", "offset"), [(0.0, (15.0, -12.0)), (3.0, (-18.0, 10.0)), (6.0, (5.0, 17.0))])
def test_close_up_at_low_tilt_keeps_the_grip_within_its_floor(
    close_renderer, close_camera, book, tilt_deg, offset
) -> None:
    """Nearly along the viewing ray the two circle-pose solutions explain the outline alike: the
    gripping point still stays within 1.5 mm, the tilt within a few degrees."""
    recipe = book.by_name("s4-medium")
    pallet = with_pin_tilt(generate_pallet([recipe], seed=12, layers=1), 0, -1, tilt_deg, azimuth_rad=2.0)
    pin = pallet.wickets[0].pins[1]
    result = close_renderer.render(pallet, view_over(pin.top_center, 305.0, (offset[0], offset[1], 0.0)), seed=2)
    truth = result.truth["wickets"][0]["pins"][1]
    best = min(
        measure_pins(result.image, close_camera, recipe.pin),
        key=lambda m: float(np.linalg.norm(m.top_center_mm - truth["top_center_mm"])),
    )
    assert np.linalg.norm(best.top_center_mm - truth["top_center_mm"]) < 0.4
    assert np.linalg.norm(best.grip_point_mm - truth["grip_point_mm"]) < 1.5
    assert abs(best.theta_deg - truth["theta_deg"]) < 4.0


def test_a_marker_in_a_close_up_is_not_a_pin(close_renderer, close_camera, book) -> None:
    """The marker's black square is a dark, nearly round blob, but light inside: no pin there."""
    recipe = book.by_name("s4-medium")
    pallet = generate_pallet([recipe], seed=3, layers=1)
    wicket = pallet.wickets[0]
    result = close_renderer.render(pallet, view_over(wicket.marker_center, 300.0), seed=1)
    marker_px = close_camera.project(np.array(result.truth["wickets"][0]["marker_center_mm"]))[0]
    found = measure_pins(result.image, close_camera, recipe.pin)
    assert all(np.linalg.norm(np.asarray(m.pixel) - marker_px) > 60 for m in found)


def test_overview_finds_wickets_and_assigns_their_own_pins(wide_renderer, wide_camera, book) -> None:
    pallet = generate_pallet([book.by_name("s1-mini")], seed=21, layers=2)
    wicket = top_layer_wickets(pallet)[6]
    result = wide_renderer.render(pallet, view_over(wicket.marker_center, FIRST_DISTANCE_MM), seed=2)
    search = find_wickets(result.image, wide_camera, book)
    assert len(search.wickets) >= 2
    truths = result.truth["wickets"]
    for found in search.wickets:
        truth = min(truths, key=lambda t: np.linalg.norm(np.array(t["marker_center_mm"]) - found.marker.center_mm))
        assert np.linalg.norm(found.marker.center_mm - truth["marker_center_mm"]) < 6.0
        assert truth["recipe"] == found.recipe.name == "s1-mini"
        for pin, pin_truth in zip(found.pins, truth["pins"], strict=True):
            error = pin.top_center_mm - np.array(pin_truth["top_center_mm"])
            assert np.all(np.abs(error[:2]) < 3.0) and abs(error[2]) < 10.0


def _moved_pin(pallet, wicket_index: int, side: int, new_top: np.ndarray):
    wickets = []
    for w in pallet.wickets:
        if w.index == wicket_index:
            pins = list(w.pins)
            old = pins[0 if side > 0 else 1]
            pins[0 if side > 0 else 1] = make_pin(w.recipe, new_top, old.axis)
            w = replace(w, pins=(pins[0], pins[1]))
        wickets.append(w)
    return replace(pallet, wickets=tuple(wickets))


def test_foreign_pin_below_in_region_is_never_assigned(wide_renderer, wide_camera, book) -> None:
    """The wicket's own +a pin is gone; a pin 80 mm lower stands inside its region: no assignment."""
    recipe = book.by_name("s4-medium")
    pallet = generate_pallet([recipe], seed=5, layers=1)
    wicket = pallet.wickets[0]
    own = wicket.pins[0]
    pallet = _moved_pin(pallet, wicket.index, +1, own.top_center + np.array([0.0, 0.0, -500.0]))
    foreign = make_pin(recipe, own.top_center + np.array([4.0, 3.0, -80.0]), np.array([0.0, 0.0, 1.0]))
    result = wide_renderer.render(
        pallet, view_over(wicket.marker_center, FIRST_DISTANCE_MM), seed=3, extra_pins=(foreign,)
    )
    search = find_wickets(result.image, wide_camera, book)
    mine = [
        w
        for w in search.wickets
        if np.linalg.norm(w.marker.center_mm - result.truth["wickets"][0]["marker_center_mm"]) < 10
    ]
    assert mine == []
    assert any("no pin found in the +a region" in item.reason for item in search.incomplete)


def test_two_equal_candidates_are_reported_ambiguous(wide_renderer, wide_camera, book) -> None:
    """A second pin at the same height, as close to the predicted spot: ambiguous, never a guess."""
    recipe = book.by_name("s4-medium")
    pallet = generate_pallet([recipe], seed=5, layers=1)
    wicket = pallet.wickets[0]
    nominal = (
        wicket.T_pallet_marker[:3, :3] @ np.array([recipe.pins.a_mm, -recipe.pins.b_mm, recipe.pins.height_mm])
        + wicket.T_pallet_marker[:3, 3]
    )
    x_dir = wicket.T_pallet_marker[:3, 0]
    pallet = _moved_pin(pallet, wicket.index, +1, nominal + 12.0 * x_dir)
    twin = make_pin(recipe, nominal - 12.0 * x_dir, wicket.T_pallet_marker[:3, 2])
    result = wide_renderer.render(
        pallet, view_over(wicket.marker_center, FIRST_DISTANCE_MM), seed=4, extra_pins=(twin,)
    )
    search = find_wickets(result.image, wide_camera, book)
    centre = np.array(result.truth["wickets"][0]["marker_center_mm"])
    assert not [w for w in search.wickets if np.linalg.norm(w.marker.center_mm - centre) < 10]
    assert any(item.reason.startswith("ambiguous") for item in search.incomplete)


@pytest.mark.parametrize(
    ("image", "words"),
    [
        (np.zeros((0, 0), np.uint8), "empty"),
        (np.zeros((1200, 1600), np.uint8), "black"),
        (np.full((1200, 1600), 255, np.uint8), "saturated"),
        (np.full((600, 800), 128, np.uint8), "800 x 600 px but the camera model is 1600 x 1200"),
        (np.zeros((1200, 1600), np.float32), "8-bit"),
        (np.full((1200, 1600), 128, np.uint8), "no contrast"),
    ],
)
def test_bad_images_are_refused(close_camera, image, words) -> None:
    with pytest.raises(VisionError, match=words):
        check_image(image, close_camera)


def test_image_without_marker_finds_nothing(close_renderer, close_camera, book) -> None:
    pallet = generate_pallet([book.by_name("s4-medium")], seed=3, layers=1)
    pin = pallet.wickets[0].pins[0]
    result = close_renderer.render(pallet, view_over(pin.top_center, 300.0), seed=5)
    search = find_wickets(result.image, close_camera, book)
    assert search.markers == () and search.wickets == ()


def test_tilt_sampling_is_realistic(book) -> None:
    pallet = generate_pallet(list(book.recipes), seed=1, layers=6)
    tilts = np.array([p.tilt_deg for w in pallet.wickets for p in w.pins])
    assert np.mean(tilts < 30) > 0.8 and tilts.max() <= 80.0 and tilts.max() > 30.0
    offsets = []
    for w in pallet.wickets:
        for side, pin in zip((1, -1), w.pins, strict=True):
            local = np.linalg.solve(w.T_pallet_marker[:3, :3], pin.top_center - w.T_pallet_marker[:3, 3])
            offsets.append(math.hypot(local[0] - side * w.recipe.pins.a_mm, local[1] + w.recipe.pins.b_mm))
    assert max(offsets) <= 15.0 + 1e-9 and max(offsets) > 8.0


def test_a_head_merged_with_dark_print_is_refused_not_mismeasured(close_renderer, close_camera, book) -> None:
    """Dark print over a third of the head's outline: the outline no longer fits, so no pin is reported."""
    recipe = book.by_name("s4-medium")
    pallet = with_pin_tilt(generate_pallet([recipe], seed=11, layers=1), 0, +1, 40.0, azimuth_rad=0.5)
    pin = pallet.wickets[0].pins[0]
    image = close_renderer.render(pallet, view_over(pin.top_center, 300.0), seed=1).image
    blob = min(
        find_blobs(image, expected_diameter_px(close_camera, recipe.pin, (120.0, 1200.0))),
        key=lambda b: np.hypot(b.ellipse.center[0] - 800, b.ellipse.center[1] - 600),
    )
    assert measure_blob(image, close_camera, blob, recipe.pin) is not None
    printed = image.copy()
    u, v = (int(c) for c in blob.ellipse.center)
    half = int(blob.ellipse.axes[0] / 2)
    printed[v - half - 20 : v + half + 20, u + half // 3 : u + half + 60] = (
        int(np.percentile(image[v - 5 : v + 5, u - 5 : u + 5], 50)) + 10
    )
    assert measure_blob(printed, close_camera, blob, recipe.pin) is None


def test_a_dark_region_that_could_hide_the_own_pin_makes_the_wicket_ambiguous(wide_renderer, wide_camera, book) -> None:
    """A head-dark patch in a region (a neighbour's marker, a head merged with print) could be the
    wicket's own pin: the wicket is reported ambiguous, not assigned whatever else stands there."""
    recipe = book.by_name("s4-medium")
    pallet = generate_pallet([recipe], seed=5, layers=1)
    wicket = pallet.wickets[0]
    result = wide_renderer.render(pallet, view_over(wicket.marker_center, FIRST_DISTANCE_MM), seed=3)
    centre = np.array(result.truth["wickets"][0]["marker_center_mm"])
    before = find_wickets(result.image, wide_camera, book)
    mine = [w for w in before.wickets if np.linalg.norm(w.marker.center_mm - centre) < 10]
    assert mine, "the wicket is complete without the patch"
    region = before.regions[before.markers.index(mine[0].marker)][0]
    own = np.asarray(mine[0].pins[0].pixel)
    spot = wide_camera.project(region.center_mm)[0]
    away = spot - own if np.linalg.norm(spot - own) > 5 else np.array([1.0, 0.0])
    patch = own + 75.0 * away / np.linalg.norm(away)  # clear of the own head, where another could stand
    assert region.contains_px(tuple(patch))
    patched = result.image.copy()
    u, v = (int(c) for c in patch)
    patched[v - 14 : v + 14, u - 22 : u + 22] = int(np.percentile(result.image, 0.5))
    after = find_wickets(patched, wide_camera, book)
    assert not [w for w in after.wickets if np.linalg.norm(w.marker.center_mm - centre) < 10]
    assert any("could hide" in item.reason for item in after.incomplete)
