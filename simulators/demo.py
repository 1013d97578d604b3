"""`wicket-cell demo`: a simulated pallet through the vision, compared with the truth.

Four quadrant shots from the first capture distance find the wickets and estimate their pins; then,
for each wicket found, the step strategy (thesis sec. 5.3): the camera moves over each pin's
estimate at the second capture distance, measures, and re-centres until the pin top is within
1 mm of the image centre. The robot is simulated: its poses are exact.
"""

from __future__ import annotations

import argparse

import numpy as np

from simulators.scene.render import Optics, Renderer
from simulators.scene.views import quadrant_views, view_over
from simulators.scene.world import generate_pallet
from vision.config import CLOSE_CAMERA, SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.geometry import apply_transform
from vision.grip import common_grip
from vision.pins import measure_pins
from vision.wickets import find_wickets

RECENTER_TOLERANCE_MM = 1.0
MAX_ITERATIONS = 3


def _fmt(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:7.2f}" for x in v) + ")"


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--layers", type=int, default=2)
    args = parser.parse_args(argv)
    book = load_recipes(SHIPPED_RECIPES)
    wide = load_camera(WIDE_CAMERA)
    close = load_camera(CLOSE_CAMERA)
    overview = Renderer(wide, Optics(f_number=11.0, focus_distance_mm=250.0))
    closeup = Renderer(close, Optics(f_number=11.0, focus_distance_mm=300.0))
    pallet = generate_pallet(list(book.recipes), seed=args.seed, layers=args.layers)
    print(
        f"pallet seed {args.seed}: {len(pallet.wickets)} wickets in {args.layers} layers, top layer "
        f"{sum(w.layer == pallet.top_layer for w in pallet.wickets)} x {pallet.wickets[-1].recipe.name}"
    )
    found: dict[int, tuple] = {}
    for shot, view in enumerate(quadrant_views(pallet, 650.0)):
        result = overview.render(pallet, view, seed=shot)
        search = find_wickets(result.image, wide, book)
        print(
            f"shot {shot}: {len(search.markers)} markers, {len(search.wickets)} wickets complete, "
            f"{len(search.incomplete)} incomplete"
        )
        for wicket in search.wickets:
            truth = min(
                result.truth["wickets"],
                key=lambda t: np.linalg.norm(np.array(t["marker_center_mm"]) - wicket.marker.center_mm),
            )
            estimates = [apply_transform(view, p.top_center_mm) for p in wicket.pins]
            found.setdefault(truth["index"], (wicket.recipe, estimates))
    print()
    print("first distance -> step strategy at the second distance (errors against the truth, pallet frame, mm)")
    for index, (recipe, estimates) in sorted(found.items()):
        placed = next(w for w in pallet.wickets if w.index == index)
        grips, axes = [], []
        print(f"wicket {index} ({recipe.name})")
        for label, estimate, true_pin in zip(("+a", "-a"), estimates, placed.pins, strict=True):
            first_error = estimate - true_pin.top_center
            target = estimate
            measured = None
            for iteration in range(1, MAX_ITERATIONS + 1):
                view = view_over(target, 300.0)
                image = closeup.render(pallet, view, seed=index * 10 + iteration).image
                pins = measure_pins(image, close, recipe.pin)
                if not pins:
                    break
                measured = pins[0]
                target = apply_transform(view, measured.top_center_mm)
                offset = np.linalg.norm(measured.top_center_mm[:2])
                if offset < RECENTER_TOLERANCE_MM:
                    break
            if measured is None:
                print(f"  pin {label}: lost at the second distance")
                continue
            grip = apply_transform(view, measured.grip_point_mm)
            axis = view[:3, :3] @ measured.axis
            grips.append(grip)
            axes.append(axis)
            print(
                f"  pin {label}: first distance error {_fmt(first_error)}   after {iteration} close-up(s): "
                f"top {_fmt(target - true_pin.top_center)}  grip {_fmt(grip - true_pin.grip_point)}  tilt "
                f"{measured.theta_deg:5.1f} (true {true_pin.tilt_deg:5.1f}) deg"
            )
        if len(grips) == 2:
            common = common_grip(grips[0], axes[0], grips[1], axes[1])
            true_common = common_grip(
                placed.pins[0].grip_point, placed.pins[0].axis, placed.pins[1].grip_point, placed.pins[1].axis
            )
            print(
                f"  common grip point error {_fmt(common.point_mm - true_common.point_mm)}, gripper yaw "
                f"{common.euler_zyx_deg[0]:.1f} deg (true {true_common.euler_zyx_deg[0]:.1f})"
            )
    missed = sum(w.layer == pallet.top_layer for w in pallet.wickets) - len(found)
    print(
        f"\n{len(found)} wickets found; {missed} top-layer wickets not complete in any quadrant shot "
        "(their pins fall outside their marker's image: the cell combines shots in the pallet frame)"
    )
    return 0
