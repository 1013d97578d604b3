"""`wicket-cell recipe ...`: teach a new wicket type from overview images, and check a recipe on others."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from cell.cli.arguments import read_image
from cell.cli.vision import read_camera_image
from vision.camera import CameraModel
from vision.config import load_camera, load_recipe, marker_spec, recipe_files, save_recipe
from vision.errors import RecipeError, VisionError
from vision.geometry import apply_transform, invert_transform
from vision.hand_eye import MIN_POSES
from vision.recipes import DEFAULT_PAYLOAD_KG, DEFAULT_PIN, MarkerSpec, PinSpec, Recipe, RecipeBook, WicketSize
from vision.teach import TaughtType, TaughtView, teach, teach_view
from vision.wickets import find_wickets

if TYPE_CHECKING:
    from cell.config import CellConfig

DEFAULT_VIEWS = 3  # the robot's views around the wicket: the fewest that give each value a spread


def _marker_option(text: str) -> tuple[str, int, float]:
    """DICTIONARY:ID:SIZE_MM, e.g. DICT_4X4_250:17:30."""
    parts = text.split(":")
    try:
        if len(parts) != 3:
            raise ValueError(text)
        return parts[0], int(parts[1]), float(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected DICTIONARY:ID:SIZE_MM (e.g. DICT_4X4_250:17:30), got {text!r}"
        ) from None


def _refuse_clashes(directory: str, marker: MarkerSpec, name: str, number: int, output: Path) -> None:
    """A marker, number or name another recipe of the folder uses would make the cell feed one type as another.
    A folder still empty holds none (the cell's first recipe being taught)."""
    if Path(directory).is_dir() and not any(Path(directory).glob("*.yaml")):
        return
    for path, other in recipe_files(directory):
        if path.resolve() == output.resolve():
            continue  # the recipe being taught again
        if other.marker_key == (marker.dictionary, marker.id):
            raise RecipeError(str(output), "marker", f"{marker.dictionary} id {marker.id} is already used by {path}")
        if other.number == number:
            raise RecipeError(str(output), "number", f"{number} is already used by {path}")
        if other.name == name:
            raise RecipeError(str(output), "name", f"{name} is already used by {path}")


def _value_dict(taught: TaughtType) -> dict[str, Any]:
    return {
        key: {
            "mean": round(value.mean, 2),
            "spread": None if value.spread is None else round(value.spread, 2),
            "per_image": [round(v, 2) for v in value.values],
        }
        for key, value in taught.values.items()
    }


def _annotate(
    folder: Path, taught: TaughtType, images: dict[str, np.ndarray], recipe: Recipe, camera: CameraModel
) -> None:
    from vision.annotate import draw_taught

    folder.mkdir(parents=True, exist_ok=True)
    for view in taught.views:
        target = folder / (Path(view.source).stem + "-taught.png")
        if not cv2.imwrite(str(target), draw_taught(images[view.source], camera, view, recipe)):
            raise VisionError(f"{target}: cannot write the picture")


def _teach_from_robot(
    config: CellConfig, marker: MarkerSpec, pin: PinSpec, wicket: WicketSize, count: int, save: Path | None
) -> tuple[dict[str, np.ndarray], list[TaughtView], list[str]]:
    """The views the robot of cell.yaml takes around the wicket at its teach place (`save`: as PNGs there,
    which `recipe teach IMAGE...` reads again)."""
    from cell.robot_calibration import cell_devices
    from cell.robot_teach import views_around_wicket

    with cell_devices(config) as station:
        taken = views_around_wicket(station, marker, pin, wicket, count)
    images = {capture.name: capture.image for capture in taken.captures}
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
        for name, image in images.items():
            if not cv2.imwrite(str(save / f"{name}.png"), image):
                raise VisionError(f"{save / name}.png: cannot write the view")
        print(f"views saved: {save}")
    return images, taken.views, taken.unreachable


def teach_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Teach a new wicket type from overview images of one well-placed wicket of it, or (--config) "
        "from views the robot takes around one laid at cell.yaml's teach place.",
    )
    parser.add_argument(
        "images", nargs="*", metavar="IMAGE", help="overviews: the marker and both pins in view (not with --config)"
    )
    parser.add_argument("--camera", help="camera YAML (image_size, camera_matrix, dist_coeffs); with IMAGE")
    parser.add_argument(
        "--config", type=Path, help="a cell.yaml: its robot and camera take the views around its teach place"
    )
    parser.add_argument("--views", type=int, help="with --config: views around the wicket (3 or more; default 3)")
    parser.add_argument("--save", type=Path, metavar="DIR", help="with --config: write the views taken as PNGs")
    parser.add_argument("--marker", required=True, type=_marker_option, help="DICTIONARY:ID:SIZE_MM")
    parser.add_argument("--name", required=True)
    parser.add_argument("--number", required=True, type=int, help="1..65535: the PLC's recipe number")
    parser.add_argument("-o", "--output", required=True, type=Path, help="the recipe YAML to write")
    parser.add_argument("--width-mm", required=True, type=float, help="the wicket's size along the pin line")
    parser.add_argument("--length-mm", required=True, type=float, help="the wicket's size across it")
    parser.add_argument("--top-diameter-mm", type=float, default=DEFAULT_PIN.top_diameter_mm)
    parser.add_argument("--grip-offset-mm", type=float, default=DEFAULT_PIN.grip_offset_mm)
    parser.add_argument("--head-thickness-mm", type=float, default=DEFAULT_PIN.head_thickness_mm)
    parser.add_argument("--shaft-diameter-mm", type=float, default=DEFAULT_PIN.shaft_diameter_mm)
    parser.add_argument("--payload-kg", type=float, default=DEFAULT_PAYLOAD_KG)
    parser.add_argument(
        "--recipes",
        help="folder of the cell's recipes: refuse a marker, number or name used there (with --config: "
        "cell.yaml's recipes unless given)",
    )
    parser.add_argument(
        "--annotate", type=Path, metavar="DIR", help="write each view annotated (marker frame, pins, a, b)"
    )
    parser.add_argument("--json", action="store_true", help="print the values with their spreads as JSON")
    args = parser.parse_args(argv)
    if (args.config is None) == (not args.images):
        parser.error("give overview IMAGEs (with --camera) or --config cell.yaml (the robot takes the views)")
    if args.config is None and args.camera is None:
        parser.error("IMAGEs need --camera: the calibrated camera YAML they were taken with")
    if args.config is None and (args.views is not None or args.save is not None):
        parser.error("--views and --save are for the robot's views: give them with --config")
    views_asked = DEFAULT_VIEWS if args.views is None else args.views
    if views_asked < MIN_POSES:
        parser.error(f"--views: at least {MIN_POSES}, got {views_asked}")
    dictionary, marker_id, size_mm = args.marker
    marker = marker_spec(dictionary, marker_id, size_mm, "--marker")
    config = _teach_config(args.config) if args.config is not None else None
    recipes = args.recipes or (str(config.recipes_folder) if config is not None else None)
    if recipes:
        _refuse_clashes(recipes, marker, args.name, args.number, args.output)
    pin = PinSpec(args.top_diameter_mm, args.grip_offset_mm, args.head_thickness_mm, args.shaft_diameter_mm)
    wicket = WicketSize(args.width_mm, args.length_mm)
    unreachable: list[str] = []
    if config is not None:
        camera = config.camera
        images, views, unreachable = _teach_from_robot(config, marker, pin, wicket, views_asked, args.save)
        source = f"{len(views)} views the robot took around the teach place of {args.config}"
    else:
        camera = load_camera(args.camera)
        images = {path: read_image(path) for path in args.images}
        views = [teach_view(image, camera, marker, pin, wicket, path) for path, image in images.items()]
        source = f"{len(images)} overview image(s)"
    taught = teach(views, pin)
    recipe = taught.recipe(args.name, args.number, marker, pin, wicket, args.payload_kg)
    save_recipe(recipe, args.output, f"Wicket type {args.name}: taught from {source} by `wicket-cell recipe teach`.")
    if args.annotate:
        _annotate(args.annotate, taught, images, recipe, camera)
    if args.json:
        print(
            json.dumps(
                {
                    "recipe": str(args.output),
                    "values": _value_dict(taught),
                    "search_region_mm": list(taught.search_region_mm),
                    "top_diameters_mm": {  # read against the marker plane, +a and -a per image
                        view.source: [round(d, 2) for d in view.diameters_mm] for view in taught.views
                    },
                    "unreachable": unreachable,
                }
            )
        )
    else:
        for key, value in taught.values.items():
            spread = "" if value.spread is None else f" (spread {value.spread:.2f} mm over {len(value.values)} images)"
            print(f"{key}: {value.mean:.2f}{spread}")
        print(f"search_region_mm: {taught.search_region_mm[0]:g} x {taught.search_region_mm[1]:g}")
        for line in unreachable:
            print(f"{line} (not taken)")
        print(f"written: {args.output}")
    return 0


def _teach_config(path: Path) -> CellConfig:
    """cell.yaml, refused before anything connects where it names no teach place."""
    from cell.config import load_cell
    from cell.robot_teach import teach_place

    config = load_cell(path)
    teach_place(config)
    return config


def check_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Find the wicket of a recipe in images, as the cell's overview would: 0 if found in each.",
    )
    parser.add_argument("recipe", help="the recipe YAML to check")
    parser.add_argument("images", nargs="+", metavar="IMAGE")
    parser.add_argument("--camera", required=True, help="camera YAML (image_size, camera_matrix, dist_coeffs)")
    args = parser.parse_args(argv)
    recipe = load_recipe(args.recipe)
    camera = load_camera(args.camera)
    book = RecipeBook((recipe,))
    missed = 0
    for path in args.images:
        search = find_wickets(read_camera_image(path, camera), camera, book)
        for wicket in search.wickets:
            to_marker = invert_transform(wicket.marker.T_camera_marker)
            tops = [apply_transform(to_marker, pin.top_center_mm) for pin in wicket.pins]
            where = "  ".join(
                f"{label} ({x:.1f}, {y:.1f}, {z:.1f})" for label, (x, y, z) in zip(("+a", "-a"), tops, strict=True)
            )
            marker_id = wicket.marker.marker_id
            print(f"{path}: found {recipe.name} (marker {marker_id}): pin tops in the marker frame {where} mm")
        for item in search.incomplete:
            print(f"{path}: not found: marker {item.marker.marker_id}: {item.reason}")
        if not search.wickets:
            missed += 1
            if not search.markers:
                print(f"{path}: not found: no marker of {recipe.marker.dictionary} in view")
    return 2 if missed else 0


COMMANDS = {"teach": teach_command, "check": check_command}


def main(argv: list[str], prog: str) -> int:
    return COMMANDS[prog.split()[-1]](argv, prog)
