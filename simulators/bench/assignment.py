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
  the gap where the camera sees it inside one of the target's search regions.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from simulators.bench.scenes import top_layer_wickets
from simulators.bench.tables import markdown
from simulators.scene.lenses import WIDE_OPTICS
from simulators.scene.render import Renderer
from simulators.scene.views import view_over
from simulators.scene.world import HEADER_MARGIN_MM, Pallet, Pin, Wicket, generate_pallet, make_pin
from vision.config import SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.geometry import apply_transform, invert_transform, make_transform
from vision.wickets import find_wickets

SEED_BASE = 700_000  # no test uses seeds this high
KINDS = ("random", "neighbour", "gap")
# A reported pin is its own wicket's pin when no other pin is nearer and it lies within the first
# distance's accuracy of it: 10 mm across the view, 25 mm in depth.
OWN_PIN_ACROSS_MM = 10.0
OWN_PIN_DEPTH_MM = 25.0
HEAD_CLEARANCE_MM = 8.0  # between the heads: touching heads merge into one blob, which is no test of the assignment


@dataclass(frozen=True)
class Outcome:
    kind: str
    wickets_checked: int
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


def _foreign_point(target: Wicket, side_index: int, rng: np.random.Generator) -> np.ndarray | None:
    """A point inside the target's search region, farther from the spot than the target's own pin
    and clear of it (two heads cannot overlap)."""
    recipe = target.recipe
    half = min(recipe.pins.search_region_mm) / 2 - 2.0
    own_pin = target.pins[side_index].top_center
    own = float(np.linalg.norm((own_pin - _spot(target, side_index))[:2]))
    if own + 8.0 > half:
        return None
    sign = 1.0 if side_index == 0 else -1.0
    for _ in range(50):
        distance = rng.uniform(own + 8.0, half)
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


def _neighbour_pallet(pallet: Pallet, target: Wicket, rng: np.random.Generator) -> tuple[Pallet, bool]:
    """A neighbour slid over the target so that one of its pins stands in a target's region."""
    others = [w for w in top_layer_wickets(pallet) if w.index != target.index]
    if not others:
        return pallet, False
    neighbour = min(
        others, key=lambda w: float(np.linalg.norm(w.T_pallet_marker[:3, 3] - target.T_pallet_marker[:3, 3]))
    )
    clearance = target.recipe.pin.top_diameter_mm + HEAD_CLEARANCE_MM
    for _ in range(20):
        side = int(rng.integers(2))
        point = _foreign_point(target, side, rng)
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
    pallet: Pallet, target: Wicket, T_pallet_camera: np.ndarray, rng: np.random.Generator
) -> tuple[Pallet, tuple[Pin, ...], bool]:
    """The top wicket beside the target's pins removed, and a lower layer's pin in the gap, seen in a region."""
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
        sign = 1.0 if rng.random() < 0.5 else -1.0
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


def _check(index: int, kind: str, seed0: int) -> Outcome:
    """Render one pallet of this kind and check every complete wicket the vision reports."""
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
            offset = pin.top_center_mm - own
            error = float(np.linalg.norm(offset))
            nearest_other = min(
                (float(np.linalg.norm(pin.top_center_mm - p)) for p in all_pins if not np.allclose(p, own)),
                default=math.inf,
            )
            if (
                float(np.linalg.norm(offset[:2])) > OWN_PIN_ACROSS_MM
                or abs(float(offset[2])) > OWN_PIN_DEPTH_MM
                or nearest_other < error
            ):
                wrong += 1
                details.append(
                    f"seed {seed} wicket {truth['index']} slot {slot}: {error:.1f} mm from its own pin, "
                    f"{nearest_other:.1f} mm from another"
                )
    ambiguous = sum(item.reason.startswith("ambiguous") for item in search.incomplete)
    return Outcome(
        kind, len(search.wickets), len(search.incomplete) - ambiguous, ambiguous, wrong, placed, tuple(details)
    )


def run(pallets: int, adversarial: int, seed0: int, workers: int) -> dict:
    kinds = ["neighbour", "gap"] * (adversarial // 2) + ["neighbour"] * (adversarial % 2)
    kinds += ["random"] * (pallets - len(kinds))
    with ProcessPoolExecutor(max_workers=workers) as pool:
        outcomes = list(pool.map(_check, range(len(kinds)), kinds, [seed0] * len(kinds), chunksize=8))
    report: dict = {}
    for kind in KINDS:
        rows = [o for o in outcomes if o.kind == kind]
        report[kind] = {
            "pallets": len(rows),
            "foreign_pin_placed": sum(o.foreign_pin_placed for o in rows),
            "wickets_checked": sum(o.wickets_checked for o in rows),
            "pins_checked": 2 * sum(o.wickets_checked for o in rows),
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
    parser.add_argument("--seed", type=int, default=SEED_BASE)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if not 0 <= args.adversarial <= args.pallets:
        parser.error("--adversarial must lie between 0 and --pallets")
    report = run(args.pallets, args.adversarial, args.seed, args.workers)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(f"Pin assignment over {args.pallets} pallets, checked in 3D against the truth (target: 0 wrong)\n")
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
