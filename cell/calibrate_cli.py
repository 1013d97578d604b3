"""`wicket-cell calibrate ...`: the calibrations a cell integrator runs once per camera setting.

    calibrate image-distance   the image distance i from images of a chessboard along the camera's axis
                               (thesis 4.4), with its 95 % interval
    calibrate camera           the camera matrix and distortion from views of a chessboard or ChArUco
                               board, with each view's fit and a coverage picture
    calibrate hand-eye         where the camera sits on the flange, from views of a fixed board and the
                               flange poses the robot reported, by every calibrateHandEye method
"""

from __future__ import annotations

import argparse
import csv
import json
import re
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np

from vision.camera_calibration import Board, View, calibrate, coverage_picture
from vision.config import load_camera, save_camera
from vision.errors import CalibrationError
from vision.geometry import make_transform, pose_transform
from vision.hand_eye import solve
from vision.image_distance import central_square_px, image_distance


def _cols_by_rows(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"(\d+)x(\d+)", text)
    if match is None or min(int(match.group(1)), int(match.group(2))) < 2:
        raise argparse.ArgumentTypeError(f"expected COLSxROWS (each at least 2), got {text!r}")
    return int(match.group(1)), int(match.group(2))


def _shot(text: str) -> tuple[Path, float]:
    path, _, z = text.rpartition("=")
    try:
        return Path(path), float(z)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected IMAGE=Z_MM, got {text!r}") from None


def _listing(listing: Path, numbers: tuple[str, ...]) -> Iterator[tuple[Path, list[float]]]:
    """The rows of a CSV with the columns image and `numbers`: the image's path (relative to the CSV) and the numbers."""
    if not listing.is_file():
        raise CalibrationError(f"{listing}: no such file")
    with listing.open(newline="") as file:
        reader = csv.DictReader(file)
        if reader.fieldnames is None or not {"image", *numbers} <= set(reader.fieldnames):
            raise CalibrationError(f"{listing}: expected the columns image and {', '.join(numbers)}, got {reader.fieldnames}")
        for line, row in enumerate(reader, start=2):
            try:
                values = [float(row[name]) for name in numbers]
            except (TypeError, ValueError):
                raise CalibrationError(f"{listing}: line {line}: {', '.join(numbers)} must be numbers, got "
                                       f"{[row[name] for name in numbers]}") from None
            yield listing.parent / row["image"], values


def shots_from_list(listing: Path) -> list[tuple[Path, float]]:
    """A CSV with the columns image and z_mm."""
    return [(path, z) for path, (z,) in _listing(listing, ("z_mm",))]


def _image_distance(args: argparse.Namespace) -> int:
    shots = list(args.shots) + (shots_from_list(args.list) if args.list else [])
    if not shots:
        raise CalibrationError("no images: give IMAGE=Z_MM arguments or --list FILE.csv")
    sizes = [central_square_px(_read_grey(path), args.pattern, str(path)) for path, _ in shots]
    found = image_distance([z for _, z in shots], sizes, args.square_mm, args.dz_mm, args.pairs)
    if args.json:
        print(json.dumps({**asdict(found), "half_width_px": found.half_width_px,
                          "squares_px": {str(p): s for (p, _), s in zip(shots, sizes)}}, indent=1))
        return 0
    print(f"image distance i = {found.i_px:.1f} px, 95 % interval {found.low_px:.1f} - {found.high_px:.1f} px "
          f"(+-{found.half_width_px:.1f}), from {found.pairs} pairs of images {found.dz_mm:g} mm apart")
    print(f"single estimates: sd {found.sd_px:.1f} px; the board {min(found.board_mm):.1f} - {max(found.board_mm):.1f} mm "
          "from the lens centre at the pairs' far images (eq. 4.18)")
    return 0


def _image_distance_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description="The image distance i from images of a chessboard taken while the "
                                     "camera moved along its axis (thesis 4.4; docs/calibration.md).")
    parser.add_argument("shots", nargs="*", type=_shot, metavar="IMAGE=Z_MM",
                        help="an image and the camera's position along its axis (larger: farther from the board)")
    parser.add_argument("--list", type=Path, help="a CSV with the columns image and z_mm (paths relative to it)")
    parser.add_argument("--pattern", type=_cols_by_rows, required=True, help="the board's inner corners, COLSxROWS (e.g. 9x6)")
    parser.add_argument("--square-mm", type=float, required=True, help="the side of a square")
    parser.add_argument("--dz-mm", type=float, default=100.0, help="the distance between the two images of a pair (default 100)")
    parser.add_argument("--pairs", type=int, default=None, help="how many pairs (default: every pair dz apart)")
    parser.add_argument("--json", action="store_true")
    return _image_distance(parser.parse_args(argv))


def _read_grey(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise CalibrationError(f"{path}: not an image OpenCV can read")
    return image


def _camera(args: argparse.Namespace) -> int:
    board = Board(args.board, args.squares, args.square_mm, args.marker_mm or 0.0, args.dictionary)
    views, not_found, size = [], [], None
    for path in args.images:
        image = _read_grey(path)
        if size is None:
            size = (image.shape[1], image.shape[0])
        elif (image.shape[1], image.shape[0]) != size:
            raise CalibrationError(f"{path}: {image.shape[1]}x{image.shape[0]} px, the first image was {size[0]}x{size[1]}")
        try:
            views.append(View(str(path), *board.detect(image, str(path))))
        except CalibrationError as error:
            not_found.append(str(error))
    if size is None:
        raise CalibrationError("no images given")
    result = calibrate(views, size, args.pixel_um)
    save_camera(result.camera, args.output)
    if args.coverage:
        cv2.imwrite(str(args.coverage), coverage_picture(views, result.views, size))
    if args.json:
        print(json.dumps({"camera": str(args.output), "rms_px": result.rms_px, "coverage": result.coverage,
                          "fx_px": float(result.camera.camera_matrix[0, 0]), "fy_px": float(result.camera.camera_matrix[1, 1]),
                          "views": [asdict(v) for v in result.views], "not_found": not_found}, indent=1))
        return 0
    matrix = result.camera.camera_matrix
    print(f"camera written to {args.output}: fx {matrix[0, 0]:.1f} px, fy {matrix[1, 1]:.1f} px, "
          f"centre ({matrix[0, 2]:.1f}, {matrix[1, 2]:.1f}) px")
    print(f"reprojection error {result.rms_px:.3f} px over {sum(v.used for v in result.views)} views; "
          f"the corners covered {100 * result.coverage:.0f} % of the image" + (f" (picture: {args.coverage})" if args.coverage else ""))
    for view in result.views:
        print(f"  {view.name}: {view.rms_px:.3f} px, {view.corners} corners" + ("" if view.used else f" SET ASIDE: {view.why}"))
    for line in not_found:
        print(f"  {line} (not used)")
    return 0


def _camera_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description="The camera matrix and lens distortion from views of a calibration "
                                     "board (docs/calibration.md).")
    parser.add_argument("images", nargs="+", type=Path)
    parser.add_argument("-o", "--output", type=Path, required=True, help="the camera YAML to write (cell.yaml's camera_file)")
    _board_options(parser)
    parser.add_argument("--pixel-um", type=float, default=None, help="the sensor's pixel size, kept in the YAML for the optics")
    parser.add_argument("--coverage", type=Path, default=None, help="write a PNG of where the corners were seen")
    parser.add_argument("--json", action="store_true")
    return _camera(parser.parse_args(argv))


POSE_COLUMNS = ("x_mm", "y_mm", "z_mm", "rx", "ry", "rz")  # the flange pose as the UR reports it (rotation vector in rad)


def _hand_eye(args: argparse.Namespace) -> int:
    camera = load_camera(args.camera)
    board = Board(args.board, args.squares, args.square_mm, args.marker_mm or 0.0, args.dictionary)
    flanges, boards, names = [], [], []
    for path, pose in _listing(args.poses, POSE_COLUMNS):
        objects, pixels = board.detect(_read_grey(path), str(path))
        ok, rvec, tvec = cv2.solvePnP(objects, pixels, camera.camera_matrix, camera.dist_coeffs)
        if not ok:
            raise CalibrationError(f"{path}: the board's pose could not be solved")
        flanges.append(pose_transform(pose))
        boards.append(make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel()))
        names.append(str(path))
    result = solve(flanges, boards)
    T = result.best.T_flange_camera
    args.output.write_text("# The camera in the flange frame (mm), by wicket-cell calibrate hand-eye "
                           f"({result.best.method}; the board kept still to {result.best.residual_mm:.2f} mm, "
                           f"{result.best.residual_deg:.3f} deg)\nT_tool_camera:\n"
                           + "".join(f"  - [{', '.join(f'{v:.6f}' for v in row)}]\n" for row in T), encoding="utf-8")
    if args.json:
        print(json.dumps({"hand_eye": str(args.output), "best": result.best.method, "views": names,
                          "fits": [{"method": f.method, "T_flange_camera": f.T_flange_camera.tolist(), "residual_mm": f.residual_mm,
                                    "residual_deg": f.residual_deg} for f in result.fits], "failed": result.failed}, indent=1))
        return 0
    print(f"hand-eye written to {args.output} ({result.best.method}), from {len(names)} views:")
    print(f"  camera in the flange frame: ({T[0, 3]:.2f}, {T[1, 3]:.2f}, {T[2, 3]:.2f}) mm")
    for fit in result.fits:
        x, y, z = fit.T_flange_camera[:3, 3]
        print(f"  {fit.method:<10} ({x:8.2f}, {y:8.2f}, {z:8.2f}) mm  the board still to {fit.residual_mm:.3f} mm, {fit.residual_deg:.4f} deg")
    for method, why in result.failed.items():
        print(f"  {method:<10} failed: {why}")
    return 0


def _board_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--board", choices=("chessboard", "charuco"), default="chessboard")
    parser.add_argument("--squares", type=_cols_by_rows, required=True, help="squares across and down, COLSxROWS (e.g. 10x7)")
    parser.add_argument("--square-mm", type=float, required=True)
    parser.add_argument("--marker-mm", type=float, default=None, help="ChArUco: the markers' side")
    parser.add_argument("--dictionary", default="DICT_5X5_100", help="ChArUco: the markers' ArUco dictionary (default DICT_5X5_100)")


def _hand_eye_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description="Where the camera sits on the flange, from views of a fixed board "
                                     "and the flange poses the robot reported (docs/calibration.md).")
    parser.add_argument("--poses", type=Path, required=True,
                        help=f"a CSV with the columns image, {', '.join(POSE_COLUMNS)} (the flange pose, UR's rotation vector)")
    parser.add_argument("--camera", type=Path, required=True, help="the calibrated camera YAML")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the hand-eye YAML to write (cell.yaml's hand_eye_file)")
    _board_options(parser)
    parser.add_argument("--json", action="store_true")
    return _hand_eye(parser.parse_args(argv))


COMMANDS = {"image-distance": _image_distance_command, "camera": _camera_command, "hand-eye": _hand_eye_command}


def main(argv: list[str], prog: str) -> int:
    return COMMANDS[prog.split()[-1]](argv, prog)
