"""`wicket-cell vision ...`: the vision on image files, for integrators and for checking by eye."""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np

from cell.cli.arguments import read_image
from vision.camera import CameraModel
from vision.config import SHIPPED_RECIPES, load_camera, load_recipe, load_recipes
from vision.errors import VisionError
from vision.images import check_image
from vision.pins import PinMeasurement, measure_pins
from vision.recipes import DEFAULT_PIN
from vision.report import pin_dict, search_dict
from vision.wickets import WicketSearch, find_wickets


def read_camera_image(path: str, camera: CameraModel) -> np.ndarray:
    return check_image(read_image(path), camera, path)


def _print_pins(pins: list[PinMeasurement]) -> None:
    if not pins:
        print("no pin found")
    for i, pin in enumerate(pins):
        x, y, z = pin.top_center_mm
        gx, gy, gz = pin.grip_point_mm
        print(
            f"pin {i}: top ({x:.2f}, {y:.2f}, {z:.2f}) mm  theta {pin.theta_deg:.2f} deg  grip ({gx:.2f}, {gy:.2f}, "
            f"{gz:.2f}) mm"
        )


def _print_search(search: WicketSearch) -> None:
    if not search.markers:
        print("no marker found")
    for w in search.wickets:
        x, y, z = w.marker.center_mm
        print(
            f"{w.recipe.name} (marker {w.marker.marker_id}) at ({x:.1f}, {y:.1f}, {z:.1f}) mm, yaw "
            f"{w.marker.yaw_deg:.1f} deg"
        )
        for label, pin in zip(("+a", "-a"), w.pins, strict=True):
            px, py, pz = pin.top_center_mm
            print(f"  pin {label}: top ({px:.2f}, {py:.2f}, {pz:.2f}) mm  theta {pin.theta_deg:.1f} deg")
        ox, oy, oz = w.grip.point_mm
        print(f"  common grip point ({ox:.2f}, {oy:.2f}, {oz:.2f}) mm, spacing {w.grip.spacing_mm:.1f} mm")
    for item in search.incomplete:
        print(f"incomplete: marker {item.marker.marker_id}: {item.reason}")


def _parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The arguments every vision command takes: an image and its camera file."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("image")
    parser.add_argument("--camera", required=True, help="camera YAML (image_size, camera_matrix, dist_coeffs)")
    return parser


def measure_pin(argv: list[str], prog: str) -> int:
    parser = _parser(prog, "Measure every pin in a close-up image (camera frame, mm).")
    parser.add_argument(
        "--recipe", help="recipe YAML for the pin geometry (default: 19.8 mm top, 25 mm grip offset, 2 mm head)"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    camera = load_camera(args.camera)
    spec = load_recipe(args.recipe).pin if args.recipe else DEFAULT_PIN
    pins = measure_pins(read_camera_image(args.image, camera), camera, spec)
    if args.json:
        print(json.dumps({"pins": [pin_dict(p) for p in pins]}))
    else:
        _print_pins(pins)
    return 0


def find(argv: list[str], prog: str) -> int:
    parser = _parser(prog, "Find wickets (marker and both pins) in an overview image.")
    parser.add_argument(
        "--recipes", default=str(SHIPPED_RECIPES), help="folder of recipe YAML files (default: the shipped ones)"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    camera = load_camera(args.camera)
    book = load_recipes(args.recipes)
    search = find_wickets(read_camera_image(args.image, camera), camera, book)
    if args.json:
        print(json.dumps(search_dict(search)))
    else:
        _print_search(search)
    return 0


def annotate(argv: list[str], prog: str) -> int:
    from vision.annotate import draw_pins, draw_search

    parser = _parser(prog, "Draw what the vision found (markers, regions, ellipses, axes, grip points).")
    parser.add_argument("--recipes", help="folder of recipes: find wickets; without it: measure pins")
    parser.add_argument("-o", "--output", required=True)
    args = parser.parse_args(argv)
    camera = load_camera(args.camera)
    book = load_recipes(args.recipes) if args.recipes else None
    image = read_camera_image(args.image, camera)
    if book is not None:
        picture = draw_search(image, camera, find_wickets(image, camera, book))
    else:
        picture = draw_pins(image, camera, measure_pins(image, camera))
    if not cv2.imwrite(args.output, picture):
        raise VisionError(f"{args.output}: cannot write the picture")
    print(args.output)
    return 0


COMMANDS = {"measure-pin": measure_pin, "find-wickets": find, "annotate": annotate}


def main(argv: list[str], prog: str) -> int:
    return COMMANDS[prog.split()[-1]](argv, prog)
