"""`wicket-cell sim render`: rendered pallet images with their ground truth, reproducible from a seed."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2

from simulators.scene.lenses import FIRST_DISTANCE_MM, SECOND_DISTANCE_MM
from simulators.scene.render import Nuisances, Optics, Renderer
from simulators.scene.views import quadrant_views, teach_views, view_over
from simulators.scene.world import generate_pallet, still_pallet
from vision.config import CLOSE_CAMERA, SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes, save_camera
from vision.errors import ConfigError

SHOT_NAMES = {"quadrants": "quadrant", "closeups": "closeup", "teach": "teach"}  # of the files they write


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description="Render a simulated pallet: PNG images plus truth JSON.")
    parser.add_argument("--seed", type=int, required=True, help="pallet seed: the same seed gives the same images")
    parser.add_argument("--layers", type=int, default=3)
    parser.add_argument("--recipes", default=str(SHIPPED_RECIPES))
    parser.add_argument(
        "--shots",
        choices=["quadrants", "closeups", "teach"],
        default="quadrants",
        help="quadrants: four overview shots; closeups: one shot over each top-layer pin; teach: three overviews "
        "of one still wicket of the first of --recipes alone on the pallet (for `recipe teach`)",
    )
    parser.add_argument("--camera", help="camera YAML (default: 8 mm lens for quadrants, 12 mm for close-ups)")
    parser.add_argument("--distance-mm", type=float, help="capture distance above the top layer (default 650 / 300)")
    parser.add_argument("--f-number", type=float, default=11.0)
    parser.add_argument("--focus-mm", type=float, help="focus distance (default: the close-up distance)")
    parser.add_argument(
        "--nuisance-scale", type=float, default=1.0, help="turn noise, reflections, artwork up (2 = harsh)"
    )
    parser.add_argument("--shadow", type=float, default=0.0, help="depth of a shadow band, 0..1")
    parser.add_argument("-o", "--output", required=True)
    args = parser.parse_args(argv)
    if args.layers < 1:
        raise ConfigError("--layers", "", "expected at least 1 layer")
    closeups = args.shots == "closeups"
    camera = load_camera(args.camera or (CLOSE_CAMERA if closeups else WIDE_CAMERA))
    distance = args.distance_mm or (SECOND_DISTANCE_MM if closeups else FIRST_DISTANCE_MM)
    focus = args.focus_mm or (300.0 if closeups else 250.0)
    nuisances = Nuisances(shadow=args.shadow).scaled(args.nuisance_scale)
    renderer = Renderer(camera, Optics(f_number=args.f_number, focus_distance_mm=focus), nuisances)
    recipes = list(load_recipes(args.recipes).recipes)
    if args.shots == "teach":
        pallet = still_pallet(recipes[0], yaw_deg=float(args.seed % 360), seed=args.seed)
    else:
        pallet = generate_pallet(recipes, seed=args.seed, layers=args.layers)
    if args.shots == "teach":
        views = teach_views(pallet.wickets[0].marker_center, distance)
    elif closeups:
        pins = [pin for w in pallet.wickets if w.layer == pallet.top_layer for pin in w.pins]
        views = [view_over(pin.top_center, distance) for pin in pins]
    else:
        views = quadrant_views(pallet, distance)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    save_camera(camera, out / "camera.yaml")
    for i, view in enumerate(views):
        result = renderer.render(pallet, view, seed=args.seed * 1000 + i)
        name = f"{SHOT_NAMES[args.shots]}-{i:02d}"
        cv2.imwrite(str(out / f"{name}.png"), result.image)
        truth = dict(result.truth, seed=args.seed, image=f"{name}.png", f_number=args.f_number, focus_mm=focus)
        (out / f"{name}.json").write_text(json.dumps(truth, indent=1), encoding="utf-8")
        print(out / f"{name}.png")
    return 0
