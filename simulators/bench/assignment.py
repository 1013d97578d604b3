"""`wicket-cell bench assignment`: pin assignment over many random pallets, checked in 3D against truth.

Each pallet is rendered from the first capture distance over one top-layer wicket, and every wicket
the vision reports complete is checked: each of its pins must be its own wicket's pin at that side
(within 10 mm across the view and 25 mm in depth: the first distance's accuracy) and nearer to
it than to any other pin in the scene. A wicket reported
incomplete or ambiguous is not wrong; it is counted apart. Three kinds of pallet:

- random: as transport leaves them;
- neighbour: a neighbouring top-layer wicket slid over the target, so that one of its pins stands
  inside one of the target's search regions, farther from the predicted spot than the target's own
  pin; on single-recipe pallets that neighbour's pins stand as far apart as the target's own;
- gap: the top-layer wicket beside the target's pins removed, and a lower layer's pin standing in
  the gap where the camera sees it inside one of the target's search regions;
- beyond: a wide wicket (2a more than half the shot's width) seen with one pin outside the shot, so
  that the overview (`find_wickets`, then the cell's `beyond_the_image`) predicts that pin from the
  marker's frame; its close-up from the second distance (the cell's own view, tilted) is rendered
  and the pin assigned there by the cell's rule (cell/pick.py `assigned`). As adversaries, half of
  these pallets have a neighbour slid so that one of its pins stands in the predicted pin's region,
  anywhere there (nearer the spot than the own pin, or farther), the others a lower layer's pin in a
  gap where the close-up sees it in that region. Each assigned pin is checked as above, in the
  close-up's camera frame.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import cast

import numpy as np

from cell.config import CellConfig, load_cell
from cell.overview import beyond_the_image
from cell.pick import PickCycle, assigned
from cell.results import SAME_WICKET_MM
from drivers.camera import Camera
from simulators import progress
from simulators.bench.scenes import top_layer_wickets
from simulators.bench.tables import markdown
from simulators.inprocess.robot import ModelRobot
from simulators.scene.lenses import WIDE_OPTICS
from simulators.scene.render import Renderer
from simulators.scene.views import view_over
from simulators.scene.world import HEADER_MARGIN_MM, Pallet, Pin, Wicket, generate_pallet, make_pin
from simulators.ur.controller import Controller
from vision.camera import CameraModel
from vision.config import SHIPPED_CONFIG, SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.geometry import apply_transform, invert_transform, make_transform
from vision.pins import measure_pins_and_hiding
from vision.wickets import find_wickets

SEED_BASE = 700_000  # no test uses seeds this high
LOG_FILE = "bench-assignment.log"  # on a terminal, where the log goes (a progress line stands for it)
KINDS = ("random", "neighbour", "gap", "beyond")
TWIN_CONFIG = SHIPPED_CONFIG / "cell-twin.yaml"  # the cell whose overview and close-ups the beyond kind takes
# A reported pin is its own wicket's pin when no other pin is nearer and it lies within the first
# distance's accuracy of it: 10 mm across the view, 25 mm in depth.
OWN_PIN_ACROSS_MM = 10.0
OWN_PIN_DEPTH_MM = 25.0
HEAD_CLEARANCE_MM = 8.0  # between the heads: touching heads merge into one blob, which is no test of the assignment


@dataclass(frozen=True)
class Outcome:
    kind: str
    wickets_checked: int
    pins_checked: int
    incomplete: int
    ambiguous: int
    wrong: int
    foreign_pin_placed: bool  # the adversarial pin was placed (some pallets leave no room for it)
    details: tuple[str, ...]


def _translated(wicket: Wicket, delta: np.ndarray) -> Wicket:
    shift = make_transform(np.eye(3), delta)
    plus, minus = (replace(p, top_center=p.top_center + delta) for p in wicket.pins)
    return replace(wicket, T_pallet_marker=shift @ wicket.T_pallet_marker, pins=(plus, minus))


def _spot(target: Wicket, side_index: int) -> np.ndarray:
    """The predicted spot of the target's pin on one side, pallet frame (eq. 4.10 in 3D)."""
    recipe = target.recipe
    sign = 1.0 if side_index == 0 else -1.0
    return apply_transform(
        target.T_pallet_marker, np.array([sign * recipe.pins.a_mm, -recipe.pins.b_mm, recipe.pins.height_mm])
    )


def _region_point(
    target: Wicket, side_index: int, rng: np.random.Generator, low_mm: float, high_mm: float
) -> np.ndarray | None:
    """A point of the target's search region at one side, `low_mm` to `high_mm` from the predicted spot in
    the marker plane at the pins' height, clear of the own pin (two heads cannot overlap); None after 50 draws."""
    recipe = target.recipe
    own_pin = target.pins[side_index].top_center
    sign = 1.0 if side_index == 0 else -1.0
    for _ in range(50):
        distance = rng.uniform(low_mm, high_mm)
        angle = rng.uniform(0, 2 * math.pi)
        local = np.array(
            [
                sign * recipe.pins.a_mm + distance * math.cos(angle),
                -recipe.pins.b_mm + distance * math.sin(angle),
                recipe.pins.height_mm,
            ]
        )
        point = apply_transform(target.T_pallet_marker, local)
        if float(np.linalg.norm((point - own_pin)[:2])) >= recipe.pin.top_diameter_mm + HEAD_CLEARANCE_MM:
            return point
    return None


def _half_region_mm(target: Wicket) -> float:
    return min(target.recipe.pins.search_region_mm) / 2 - 2.0


def _foreign_point(target: Wicket, side_index: int, rng: np.random.Generator) -> np.ndarray | None:
    """A point inside the target's search region, farther from the spot than the target's own pin
    and clear of it (two heads cannot overlap)."""
    half = _half_region_mm(target)
    own = float(np.linalg.norm((target.pins[side_index].top_center - _spot(target, side_index))[:2]))
    if own + 8.0 > half:
        return None
    return _region_point(target, side_index, rng, own + 8.0, half)


Placement = Callable[[Wicket, int, np.random.Generator], "np.ndarray | None"]  # target, side index -> a point


def _near_the_spot(target: Wicket, side_index: int, rng: np.random.Generator) -> np.ndarray | None:
    """A point of the target's search region at one side, drawn the denser the nearer the predicted spot
    (nearer it than the own pin, or farther), clear of the own pin."""
    return _region_point(target, side_index, rng, 0.0, _half_region_mm(target))


def _nearer_than_own(target: Wicket, side_index: int, rng: np.random.Generator) -> np.ndarray | None:
    """A point nearer the predicted spot than the target's own pin, clear of it (room for that needs the
    own pin well off the spot: `_off_the_spot`)."""
    recipe = target.recipe
    spot = _spot(target, side_index)
    own_pin = target.pins[side_index].top_center
    own = float(np.linalg.norm((own_pin - spot)[:2]))
    for _ in range(200):
        distance, angle = rng.uniform(0.0, own), rng.uniform(0, 2 * math.pi)
        point = spot + target.T_pallet_marker[:3, :3] @ np.array([math.cos(angle), math.sin(angle), 0.0]) * distance
        if float(np.linalg.norm((point - own_pin)[:2])) >= recipe.pin.top_diameter_mm + HEAD_CLEARANCE_MM:
            return point
    return None


def _off_the_spot(pallet: Pallet, target: Wicket, side_index: int, rng: np.random.Generator) -> Pallet:
    """The target's own pin at one side moved 14 to 15 mm off its predicted spot (the most that wrinkles
    move a pin on the twin), in the marker plane."""
    spot = _spot(target, side_index)
    pin = target.pins[side_index]
    angle = rng.uniform(0, 2 * math.pi)
    off = target.T_pallet_marker[:3, :3] @ np.array([math.cos(angle), math.sin(angle), 0.0]) * rng.uniform(14.0, 15.0)
    delta = spot + off - pin.top_center
    delta -= target.T_pallet_marker[:3, 2] * float(delta @ target.T_pallet_marker[:3, 2])  # keep its height
    pins = list(target.pins)
    pins[side_index] = replace(pin, top_center=pin.top_center + delta)
    moved = replace(target, pins=(pins[0], pins[1]))
    return replace(pallet, wickets=tuple(moved if w.index == target.index else w for w in pallet.wickets))


def _neighbour_pallet(
    pallet: Pallet,
    target: Wicket,
    rng: np.random.Generator,
    place: Placement = _foreign_point,
    side_index: int | None = None,
) -> tuple[Pallet, bool]:
    """A neighbour slid over the target so that one of its pins stands in a target's region (at
    `side_index`, else either), where `place` puts it."""
    others = [w for w in top_layer_wickets(pallet) if w.index != target.index]
    if not others:
        return pallet, False
    neighbour = min(
        others, key=lambda w: float(np.linalg.norm(w.T_pallet_marker[:3, 3] - target.T_pallet_marker[:3, 3]))
    )
    clearance = target.recipe.pin.top_diameter_mm + HEAD_CLEARANCE_MM
    for _ in range(20):
        drawn = int(rng.integers(2))
        point = place(target, drawn if side_index is None else side_index, rng)
        if point is None:
            continue
        pin = neighbour.pins[int(rng.integers(2))]
        moved = _translated(neighbour, np.array([point[0] - pin.top_center[0], point[1] - pin.top_center[1], 0.0]))
        if all(
            float(np.linalg.norm((a.top_center - b.top_center)[:2])) >= clearance
            for a in moved.pins
            for b in target.pins
        ):
            wickets = tuple(moved if w.index == neighbour.index else w for w in pallet.wickets)
            return replace(pallet, wickets=wickets), True
    return pallet, False


def _gap_pallet(
    pallet: Pallet,
    target: Wicket,
    T_pallet_camera: np.ndarray,
    rng: np.random.Generator,
    side: float | None = None,
) -> tuple[Pallet, tuple[Pin, ...], bool]:
    """The top wicket beside the target's pins removed, and a lower layer's pin in the gap, seen from
    `T_pallet_camera` in a region (at `side`, +1 or -1, else either)."""
    header_out = target.T_pallet_marker[:3, :3] @ np.array([0.0, -1.0, 0.0])  # from the pins toward the header edge
    pin_line = apply_transform(target.T_pallet_marker, np.array([0.0, -target.recipe.pins.b_mm, 0.0]))

    def beside(w: Wicket) -> bool:
        offset = w.T_pallet_marker[:3, 3] - pin_line
        return (
            w.index != target.index
            and w.layer == target.layer
            and float(offset @ header_out) > 0
            and abs(float(offset @ target.T_pallet_marker[:3, 0])) < target.recipe.wicket.width_mm
        )

    wickets = tuple(w for w in pallet.wickets if not beside(w))
    lower = [w for w in wickets if w.layer == target.layer - 1]
    if not lower:
        return replace(pallet, wickets=wickets), (), False
    camera_position = T_pallet_camera[:3, 3]
    footprint = apply_transform(target.T_pallet_marker, target.footprint_local)
    edge_normal = header_out[:2] / np.linalg.norm(header_out[:2])
    edge_offset = float(footprint[0, :2] @ edge_normal)  # the header edge: corners 0 and 1
    donor = lower[int(rng.integers(len(lower)))]
    width, height = target.recipe.pins.search_region_mm
    if height / 2 - HEADER_MARGIN_MM < 1.0:
        return replace(pallet, wickets=wickets), (), False  # the regions stay within the target's own bag
    for _ in range(50):
        # In the strip of a region that reaches past the header edge, at the pins' height ...
        drawn = 1.0 if rng.random() < 0.5 else -1.0
        sign = drawn if side is None else side
        beyond = HEADER_MARGIN_MM + rng.uniform(0.5, height / 2 - HEADER_MARGIN_MM - 0.5)
        local = np.array(
            [
                sign * target.recipe.pins.a_mm + rng.uniform(-0.45, 0.45) * width,
                -target.recipe.pins.b_mm - beyond,
                target.recipe.pins.height_mm,
            ]
        )
        point = apply_transform(target.T_pallet_marker, local)
        # ... then along the camera ray down to the lower layer's pins: the same pixel, 80 mm deeper.
        ray = point - camera_position
        hit = camera_position + ray * (donor.pins[0].top_center[2] - camera_position[2]) / ray[2]
        at_surface = camera_position + ray * (target.T_pallet_marker[2, 3] - camera_position[2]) / ray[2]
        if float(at_surface[:2] @ edge_normal) <= edge_offset + 1.0:
            continue  # the target's own bag would hide it
        extra = make_pin(donor.recipe, hit, donor.pins[0].axis)
        return replace(pallet, wickets=wickets), (extra,), True
    return replace(pallet, wickets=wickets), (), False


def _wrong(pin_mm: np.ndarray, own_mm: np.ndarray, others_mm: list[np.ndarray]) -> str | None:
    """Why a reported pin top (camera frame, as the truth's) is not its own wicket's pin at its side; None if it is."""
    offset = pin_mm - own_mm
    error = float(np.linalg.norm(offset))
    nearest_other = min((float(np.linalg.norm(pin_mm - p)) for p in others_mm), default=math.inf)
    if (
        float(np.linalg.norm(offset[:2])) > OWN_PIN_ACROSS_MM
        or abs(float(offset[2])) > OWN_PIN_DEPTH_MM
        or nearest_other < error
    ):
        return f"{error:.1f} mm from its own pin, {nearest_other:.1f} mm from another"
    return None


def _check(index: int, kind: str, seed0: int) -> Outcome:
    """Render one pallet of this kind and check every complete wicket the vision reports."""
    if kind == "beyond":
        return _check_beyond(index, seed0)
    book = load_recipes(SHIPPED_RECIPES)
    camera = load_camera(WIDE_CAMERA)
    renderer = Renderer(camera, WIDE_OPTICS)
    seed = seed0 + index
    rng = np.random.default_rng([seed, 17])
    recipes = list(book.recipes)
    chosen = recipes if kind == "random" or rng.random() < 0.5 else [recipes[int(rng.integers(len(recipes)))]]
    pallet = generate_pallet(chosen, seed=seed, layers=2 if kind == "gap" else int(rng.integers(1, 4)))
    target = top_layer_wickets(pallet)[int(rng.integers(len(top_layer_wickets(pallet))))]
    view = view_over(target.marker_center, rng.uniform(600.0, 750.0), (rng.uniform(-60, 60), rng.uniform(-60, 60), 0.0))
    extra: tuple[Pin, ...] = ()
    placed = False
    if kind == "neighbour":
        pallet, placed = _neighbour_pallet(pallet, target, rng)
    elif kind == "gap":
        pallet, extra, placed = _gap_pallet(pallet, target, view, rng)
    result = renderer.render(pallet, view, seed=index, extra_pins=extra)
    T_camera_pallet = invert_transform(view)
    all_pins = [np.array(p["top_center_mm"]) for t in result.truth["wickets"] for p in t["pins"]]
    all_pins += [apply_transform(T_camera_pallet, p.top_center) for p in extra]
    search = find_wickets(result.image, camera, book)
    wrong, details = 0, []
    for found in search.wickets:
        truth = min(
            result.truth["wickets"],
            key=lambda t: float(np.linalg.norm(np.array(t["marker_center_mm"]) - found.marker.center_mm)),
        )
        for slot, pin in enumerate(found.pins):
            own = np.array(truth["pins"][slot]["top_center_mm"])
            why = _wrong(pin.top_center_mm, own, [p for p in all_pins if not np.allclose(p, own)])
            if why is not None:
                wrong += 1
                details.append(f"seed {seed} wicket {truth['index']} slot {slot}: {why}")
    ambiguous = sum(item.reason.startswith("ambiguous") for item in search.incomplete)
    return Outcome(
        kind,
        len(search.wickets),
        2 * len(search.wickets),
        len(search.incomplete) - ambiguous,
        ambiguous,
        wrong,
        placed,
        tuple(details),
    )


@cache
def _twin_cell() -> tuple[CellConfig, PickCycle]:
    """The twin's cell, for its overview's prediction and its close-up views (no shot taken, no move made)."""
    config = load_cell(TWIN_CONFIG)
    no_camera = cast(Camera, None)  # the bench renders the shots itself
    return config, PickCycle(config, ModelRobot(Controller(config.file.devices.robot.model, 1.0)), no_camera)


def _one_pin_outside(
    target: Wicket, camera: CameraModel, distance_mm: float, rng: np.random.Generator
) -> tuple[np.ndarray, int] | None:
    """A view from `distance_mm` above the target's marker, shifted along its pin line so that the marker and
    one pin's spot are in the image and the other's (its side index returned) is not."""
    outside = int(rng.integers(2))
    toward_kept = target.T_pallet_marker[:3, 0] * (1.0 if outside == 1 else -1.0)  # +a is side index 0
    spots = [_spot(target, i) for i in (0, 1)]
    for _ in range(50):
        shift = toward_kept * rng.uniform(0.0, target.recipe.pins.a_mm) + [*rng.uniform(-40, 40, 2), 0.0]
        view = view_over(target.marker_center, distance_mm, tuple(shift))
        u, v = camera.project(apply_transform(invert_transform(view), np.array([target.marker_center, *spots]))).T
        inside = (u > 60) & (u < camera.width - 60) & (v > 60) & (v < camera.height - 60)
        beyond = (u < -20) | (u > camera.width + 20) | (v < -20) | (v > camera.height + 20)
        if inside[0] and inside[1 + (1 - outside)] and beyond[1 + outside]:
            return view, outside
    return None


def _check_beyond(index: int, seed0: int) -> Outcome:
    """A wide wicket with one pin outside the overview shot: the overview predicts it from the marker's
    frame, its close-up assigns it; the assigned pin is checked against the truth."""
    config, cycle = _twin_cell()
    book, camera = config.recipes, config.camera
    renderer = Renderer(camera, WIDE_OPTICS)
    seed = seed0 + index
    rng = np.random.default_rng([seed, 23])
    half_shot_mm = camera.width / 2 / camera.focal_px * config.file.capture.first_distance_mm
    wide = [r for r in book.recipes if r.pins.a_mm > half_shot_mm / 2]
    gap, crowded = index % 2 == 1, index % 4 == 0
    pallet = generate_pallet([wide[int(rng.integers(len(wide)))]], seed=seed, layers=2 if gap else 1)
    target = top_layer_wickets(pallet)[int(rng.integers(len(top_layer_wickets(pallet))))]
    chosen = _one_pin_outside(target, camera, config.file.capture.first_distance_mm, rng)
    if chosen is None:
        return Outcome("beyond", 0, 0, 1, 0, 0, False, ())  # no view leaves one pin outside
    view, outside = chosen
    distance = config.file.capture.second_distance_mm
    extra: tuple[Pin, ...] = ()
    if gap:  # seen from about where the close-up will stand
        close = cycle.close_up_view(_spot(target, outside), distance)
        pallet, extra, placed = _gap_pallet(pallet, target, close, rng, 1.0 if outside == 0 else -1.0)
    elif crowded:  # the own pin off the spot, and a neighbour's nearer it
        pallet = _off_the_spot(pallet, target, outside, rng)
        target = next(w for w in pallet.wickets if w.index == target.index)
        pallet, placed = _neighbour_pallet(pallet, target, rng, _nearer_than_own, outside)
    else:
        pallet, placed = _neighbour_pallet(pallet, target, rng, _near_the_spot, outside)
    target = next(w for w in pallet.wickets if w.index == target.index)
    search = find_wickets(renderer.render(pallet, view, seed=index, extra_pins=extra).image, camera, book)
    items = [(i, apply_transform(view, i.marker.center_mm)) for i in search.incomplete]
    near = [i for i, at in items if float(np.linalg.norm(at - target.marker_center)) < SAME_WICKET_MM]
    found = beyond_the_image(near[0], camera, view, "overview") if near else None
    if found is None or not any(found.predicted):
        return Outcome("beyond", 0, 0, 1, 0, 0, placed, ())
    # The wicket whose marker the overview saw there (a neighbour slid over the target may hide the target's).
    truth = min(pallet.wickets, key=lambda w: float(np.linalg.norm(w.marker_center - found.marker_mm)))
    checked, wrong, details = 0, 0, list[str]()
    for slot in (0, 1):
        prediction = found.prediction(slot)
        if prediction is None:
            continue
        close = cycle.close_up_view(found.pin_tops_mm[slot], distance)
        image = renderer.render(pallet, close, seed=index + 1 + slot, extra_pins=extra).image
        pins, hiding = measure_pins_and_hiding(image, camera, found.recipe.pin)
        seen = [(apply_transform(close, p.top_center_mm), p) for p in pins]
        pin = assigned(seen, hiding, close, prediction, found.recipe, camera)
        if pin is None or isinstance(pin, str):  # the cell skips the wicket here
            return Outcome("beyond", 0, checked, int(pin is None), int(pin is not None), wrong, placed, tuple(details))
        to_close = invert_transform(close)
        own = truth.pins[slot].top_center
        others = [p.top_center for w in pallet.wickets for p in w.pins if p is not truth.pins[slot]]
        why = _wrong(
            apply_transform(to_close, pin[0]),
            apply_transform(to_close, own),
            [apply_transform(to_close, p) for p in others + [p.top_center for p in extra]],
        )
        checked += 1
        if why is not None:
            wrong += 1
            details.append(f"seed {seed} wicket {truth.index} slot {slot}: {why}")
    return Outcome("beyond", 1, checked, 0, 0, wrong, placed, tuple(details))


def run(pallets: int, adversarial: int, seed0: int, workers: int, beyond: int) -> dict:
    """`pallets` of the first three kinds (`adversarial` of them neighbour or gap), then `beyond` of the last."""
    kinds = ["neighbour", "gap"] * (adversarial // 2) + ["neighbour"] * (adversarial % 2)
    kinds += ["random"] * (pallets - len(kinds)) + ["beyond"] * beyond
    with ProcessPoolExecutor(max_workers=workers) as pool:
        outcomes = list(progress.each(pool.map(_check, range(len(kinds)), kinds, [seed0] * len(kinds), chunksize=8)))
    report: dict = {}
    for kind in KINDS:
        rows = [o for o in outcomes if o.kind == kind]
        report[kind] = {
            "pallets": len(rows),
            "foreign_pin_placed": sum(o.foreign_pin_placed for o in rows),
            "wickets_checked": sum(o.wickets_checked for o in rows),
            "pins_checked": sum(o.pins_checked for o in rows),
            "incomplete": sum(o.incomplete for o in rows),
            "ambiguous": sum(o.ambiguous for o in rows),
            "wrong": sum(o.wrong for o in rows),
            "wrong_details": [d for o in rows for d in o.details],
        }
    report["total_wrong"] = sum(report[k]["wrong"] for k in KINDS)
    return report


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--pallets", type=int, default=1000)
    parser.add_argument(
        "--adversarial",
        type=int,
        default=250,
        help="of the pallets, built so that a foreign pin lies in a search region (default 250)",
    )
    parser.add_argument(
        "--beyond",
        type=int,
        default=200,
        help="more pallets whose wide target has a pin outside the shot, assigned in its close-up (default 200)",
    )
    parser.add_argument("--seed", type=int, default=SEED_BASE)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", action="store_true")
    progress.add_log_option(parser, LOG_FILE)
    args = parser.parse_args(argv)
    if not 0 <= args.adversarial <= args.pallets:
        parser.error("--adversarial must lie between 0 and --pallets")
    if args.beyond < 0:
        parser.error("--beyond must not be negative")
    with progress.shown("bench assignment", args.pallets + args.beyond, "pallets", args.log, Path(LOG_FILE)):
        report = run(args.pallets, args.adversarial, args.seed, args.workers, args.beyond)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(
        f"Pin assignment over {args.pallets + args.beyond} pallets, checked in 3D against the truth (target: 0 wrong)\n"
    )
    header = [
        "kind",
        "pallets",
        "foreign pin placed",
        "wickets checked",
        "pins checked",
        "incomplete",
        "ambiguous",
        "wrong",
    ]
    keys = ("pallets", "foreign_pin_placed", "wickets_checked", "pins_checked", "incomplete", "ambiguous", "wrong")
    print(markdown(header, [[kind] + [str(report[kind][k]) for k in keys] for kind in KINDS]))
    for kind in KINDS:
        for line in report[kind]["wrong_details"]:
            print(f"- {line}")
    print(f"\nWrong in total: **{report['total_wrong']}**.")
    return 0
