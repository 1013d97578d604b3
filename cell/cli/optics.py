"""`wicket-cell optics ...`: lens and light planning for the wrist camera (docs/optics.md).

optics dof    depth-of-field borders for one or more f-numbers
optics fov    the field of view at a distance, or the distance for a field of view
optics plan   the f-numbers that keep every capture distance sharp, diffraction counted
optics light  the illuminance a shutter time and ISO need (eq. 2.17)
"""

from __future__ import annotations

import argparse
import json
import math
import re
from dataclasses import asdict
from typing import Any

from cell.cli.arguments import int_pair, numbers
from vision.errors import OpticsError
from vision.optics import (
    F_NUMBERS,
    GREEN_NM,
    TABLE_3_3_CALIBRATION,
    Distance,
    depth_of_field,
    field_of_view,
    illuminance_lux,
    plan_aperture,
    working_distance_mm,
)

THESIS_SHARP = ("160:1", "700:5")  # the thesis' plan: focused at 200 mm, 1 px 40 mm nearer, 5 px 500 mm farther


def _image_px(text: str) -> tuple[int, int]:
    return int_pair(text, "WIDTHxHEIGHT in pixels")


def _sharp(text: str) -> Distance:
    match = re.fullmatch(r"([0-9.]+):([0-9.]+)", text)
    if match is None:
        raise argparse.ArgumentTypeError(f"expected DISTANCE_MM:BLUR_PX, got {text!r}")
    return Distance(float(match.group(1)), float(match.group(2)))


def _mm(value: float) -> str:
    return "infinity" if math.isinf(value) else f"{value:.2f}"


def _finite(value: Any) -> Any:
    """JSON has no infinity: an infinite border is null."""
    if isinstance(value, float) and math.isinf(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _dof(args: argparse.Namespace) -> tuple[Any, list[str]]:
    near_coc, far_coc = args.coc_px * args.pixel_um * 1e-3, (args.far_coc_px or args.coc_px) * args.pixel_um * 1e-3
    rows = [
        (
            depth_of_field(args.focal_mm, args.distance_mm, n, near_coc),
            depth_of_field(args.focal_mm, args.distance_mm, n, far_coc),
        )
        for n in args.f_number
    ]
    lines = [
        f"depth of field: {args.focal_mm:g} mm lens focused at {args.distance_mm:g} mm, circle of confusion "
        f"{args.coc_px:g} px (near) and {args.far_coc_px or args.coc_px:g} px (far) of {args.pixel_um:g} um",
        "",
        "| f-number | near border mm | far border mm | hyperfocal mm (far circle) |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {near.f_number:g} | {_mm(near.near_mm)} | {_mm(far.far_mm)} | {_mm(far.hyperfocal_mm)} |"
        for near, far in rows
    ]
    document = [
        {
            "f_number": near.f_number,
            "near_mm": near.near_mm,
            "far_mm": far.far_mm,
            "hyperfocal_mm": far.hyperfocal_mm,
            "near_coc_mm": near.coc_mm,
            "far_coc_mm": far.coc_mm,
        }
        for near, far in rows
    ]
    return document, lines


def _fov(args: argparse.Namespace) -> tuple[Any, list[str]]:
    width_px, height_px = args.image_px
    if args.field_mm is not None:
        sensor_mm = width_px * args.pixel_um * 1e-3
        distance = working_distance_mm(args.focal_mm, args.field_mm, sensor_mm)
        return (
            {
                "focal_mm": args.focal_mm,
                "field_mm": args.field_mm,
                "sensor_width_mm": sensor_mm,
                "distance_mm": distance,
            },
            [
                f"a {args.field_mm:g} mm wide field with a {args.focal_mm:g} mm lens on {sensor_mm:.2f} mm of sensor: "
                f"object distance {distance:.1f} mm"
            ],
        )
    if args.distance_mm is None:
        raise OpticsError("give --distance-mm (the field of view there) or --field-mm (the distance for that field)")
    view = field_of_view(args.focal_mm, args.distance_mm, args.image_px, args.pixel_um)
    return (
        asdict(view),
        [
            f"at {view.distance_mm:g} mm a {view.focal_mm:g} mm lens sees {view.width_mm:.1f} x {view.height_mm:.1f} "
            "mm "
            f"({view.mm_per_px * 1000:.1f} um per pixel)"
        ],
    )


def _plan(args: argparse.Namespace) -> tuple[Any, list[str]]:
    distances = args.sharp or [_sharp(text) for text in THESIS_SHARP]
    plan = plan_aperture(
        args.focal_mm, args.focus_mm, distances, args.pixel_um, tuple(args.f_number), args.wavelength_nm
    )
    header = " | ".join(f"blur at {d.object_mm:g} mm (<= {d.allowed_px:g} px)" for d in distances)
    lines = [
        f"aperture plan: {args.focal_mm:g} mm lens focused at {args.focus_mm:g} mm, {args.pixel_um:g} um pixels, "
        f"diffraction at {args.wavelength_nm:g} nm",
        "",
        f"| f-number | {header} | Airy disk px | sharp |",
        "|---|" + "---|" * len(distances) + "---|---|",
    ]
    lines += [
        f"| {c.f_number:g} | "
        + " | ".join(f"{b:.2f}" for b in c.blur_px)
        + f" | {c.airy_px:.2f} | {'yes' if c.sharp else 'no'} |"
        for c in plan.checks
    ]
    lines += ["", plan.verdict()]
    document = {
        "distances": [asdict(d) for d in distances],
        "checks": [asdict(c) for c in plan.checks],
        "best_f_number": plan.best.f_number,
        "sharp_range": plan.sharp_range,
        "diffraction_limited": plan.diffraction_limited,
        "verdict": plan.verdict(),
    }
    return document, lines


def _light(args: argparse.Namespace) -> tuple[Any, list[str]]:
    rows = [
        (n, iso, illuminance_lux(n, args.shutter_ms, iso, args.calibration)) for n in args.f_number for iso in args.iso
    ]
    lines = [
        f"illuminance for a {args.shutter_ms:g} ms shutter, calibration constant {args.calibration:g} (eq. 2.17)",
        "",
        "| f-number | ISO | lux |",
        "|---|---|---|",
    ]
    lines += [f"| {n:g} | {iso:g} | {lux:.0f} |" for n, iso, lux in rows]
    return [{"f_number": n, "iso": iso, "lux": lux} for n, iso, lux in rows], lines


def _parser(prog: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog, description="Lens and light planning for the wrist camera (docs/optics.md)."
    )
    views = parser.add_subparsers(dest="view", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--json", action="store_true", help="print JSON (an infinite border is null)")
    dof = views.add_parser("dof", parents=[common], help="depth-of-field borders")
    dof.add_argument("--focal-mm", type=float, required=True)
    dof.add_argument("--distance-mm", type=float, required=True, help="where the lens is focused")
    dof.add_argument("--f-number", type=numbers, default=[32.0], help="one or more, comma-separated (default 32)")
    dof.add_argument("--coc-px", type=float, default=1.0, help="circle of confusion, a diameter in pixels (default 1)")
    dof.add_argument(
        "--far-coc-px", type=float, default=None, help="for the far border, if not --coc-px (the thesis: 5)"
    )
    dof.add_argument("--pixel-um", type=float, default=4.4)
    fov = views.add_parser("fov", parents=[common], help="field of view at a distance, or the distance for a field")
    fov.add_argument("--focal-mm", type=float, required=True)
    fov.add_argument("--distance-mm", type=float, default=None)
    fov.add_argument("--field-mm", type=float, default=None, help="a field width to find the object distance for")
    fov.add_argument("--image-px", type=_image_px, default=(1600, 1200), help="WIDTHxHEIGHT (default 1600x1200)")
    fov.add_argument("--pixel-um", type=float, default=4.4)
    plan = views.add_parser("plan", parents=[common], help="f-numbers that keep every capture distance sharp")
    plan.add_argument("--focal-mm", type=float, required=True)
    plan.add_argument("--focus-mm", type=float, required=True, help="where the lens is focused")
    plan.add_argument(
        "--sharp",
        type=_sharp,
        action="append",
        metavar="DISTANCE_MM:BLUR_PX",
        help=f"a distance and the blur it allows; repeat (default: the thesis' {' and '.join(THESIS_SHARP)})",
    )
    plan.add_argument(
        "--f-number", type=numbers, default=list(F_NUMBERS), help="the f-numbers to try (default: the full stops)"
    )
    plan.add_argument("--pixel-um", type=float, default=4.4)
    plan.add_argument("--wavelength-nm", type=float, default=GREEN_NM)
    light = views.add_parser("light", parents=[common], help="illuminance for a shutter time and ISO")
    light.add_argument("--f-number", type=numbers, default=[32.0, 64.0])
    light.add_argument("--shutter-ms", type=float, default=20.0)
    light.add_argument("--iso", type=numbers, default=[3200, 6400, 10000, 20000, 40000])
    light.add_argument(
        "--calibration",
        type=float,
        default=TABLE_3_3_CALIBRATION,
        help=f"the incident-light constant C (default {TABLE_3_3_CALIBRATION:g}, what Table 3.3 implies)",
    )
    return parser


def main(argv: list[str], prog: str = "wicket-cell optics") -> int:
    args = _parser(prog).parse_args(argv)
    document, lines = {"dof": _dof, "fov": _fov, "plan": _plan, "light": _light}[args.view](args)
    print(json.dumps(_finite(document), indent=2) if args.json else "\n".join(lines))
    return 0
