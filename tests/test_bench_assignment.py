"""The assignment benchmark's scenes and its 3D check (the full 1000-pallet run is `wicket-cell bench assignment`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from simulators.bench import assignment
from simulators.bench.scenes import top_layer_wickets
from simulators.scene.world import generate_pallet
from vision.geometry import apply_transform

TEST_SEED = 500_300  # the tests' own: the bench's seeds are its figures' (tests/test_bench_seeds.py)
CROWDED_SEED = TEST_SEED + 25  # a crowded beyond pallet whose neighbour's head the nearest-head rule takes


def test_neighbour_pin_is_placed_inside_the_region_and_clear_of_the_own_pins(book) -> None:
    pallet = generate_pallet([book.by_name("s4-medium")], seed=31, layers=1)
    target = top_layer_wickets(pallet)[2]
    moved, placed = assignment._neighbour_pallet(pallet, target, np.random.default_rng(3))
    assert placed
    changed = [
        w
        for w, before in zip(moved.wickets, pallet.wickets, strict=True)
        if not np.allclose(w.T_pallet_marker, before.T_pallet_marker)
    ]
    assert len(changed) == 1 and changed[0].index != target.index
    region_w, region_h = target.recipe.pins.search_region_mm
    local = [
        np.linalg.solve(target.T_pallet_marker[:3, :3], p.top_center - target.T_pallet_marker[:3, 3])
        for p in changed[0].pins
    ]
    inside = [
        abs(abs(x) - target.recipe.pins.a_mm) < region_w / 2 and abs(y + target.recipe.pins.b_mm) < region_h / 2
        for x, y, _ in local
    ]
    assert any(inside)
    clearance = min(np.linalg.norm((a.top_center - b.top_center)[:2]) for a in changed[0].pins for b in target.pins)
    assert clearance >= target.recipe.pin.top_diameter_mm + assignment.HEAD_CLEARANCE_MM


def test_small_run_has_no_wrong_pin_and_places_the_foreign_pins() -> None:
    report = assignment.run(pallets=6, adversarial=4, seed0=TEST_SEED, workers=1, beyond=4)
    assert report["total_wrong"] == 0
    assert report["neighbour"]["pallets"] == 2 and report["gap"]["pallets"] == 2 and report["random"]["pallets"] == 2
    assert report["beyond"]["pallets"] == 4 and report["beyond"]["pins_checked"] >= 1
    assert report["neighbour"]["foreign_pin_placed"] + report["gap"]["foreign_pin_placed"] >= 3
    assert sum(report[k]["wickets_checked"] for k in assignment.KINDS) >= 3


def test_the_check_counts_swapped_pins_as_wrong(monkeypatch) -> None:
    """A vision that swapped each wicket's two pins must be caught."""
    real = assignment.find_wickets

    def swapped(*args, **kwargs):
        search = real(*args, **kwargs)
        return replace(search, wickets=tuple(replace(w, pins=(w.pins[1], w.pins[0])) for w in search.wickets))

    monkeypatch.setattr(assignment, "find_wickets", swapped)
    outcome = assignment._check(0, "random", TEST_SEED + 3)
    assert outcome.wickets_checked >= 1 and outcome.wrong == 2 * outcome.wickets_checked


def test_the_beyond_check_catches_a_close_up_that_takes_the_head_nearest_the_prediction(monkeypatch) -> None:
    """A crowded beyond pallet (the own pin off the predicted spot, a neighbour's head nearer it): the
    rule the close-ups used for predicted pins before, the head nearest the prediction within the search
    region's reach, takes the neighbour's, and the bench counts it wrong; the assignment leaves it ambiguous."""
    real = assignment.assigned

    def nearest(seen, hiding, T_pallet_camera, prediction, recipe, camera):
        spot = apply_transform(
            prediction.T_pallet_marker,
            np.array([prediction.side * recipe.pins.a_mm, -recipe.pins.b_mm, recipe.pins.height_mm]),
        )
        top, pin = min(seen, key=lambda tp: float(np.linalg.norm(tp[0] - spot)))
        return (top, pin) if np.linalg.norm((top - spot)[:2]) <= np.hypot(*recipe.pins.search_region_mm) / 2 else None

    monkeypatch.setattr(assignment, "assigned", nearest)
    taken = assignment._check_beyond(0, CROWDED_SEED)
    assert taken.pins_checked == 1 and taken.wrong == 1
    monkeypatch.setattr(assignment, "assigned", real)
    refused = assignment._check_beyond(0, CROWDED_SEED)
    assert refused.wrong == 0 and refused.ambiguous == 1
