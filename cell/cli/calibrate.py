"""`wicket-cell calibrate ...`: the calibrations a cell integrator runs once per camera setting.

    calibrate image-distance   the image distance i from images of a chessboard along the camera's axis
                               (thesis 4.4), with its 95 % interval
    calibrate camera           the camera matrix and distortion from views of a chessboard or ChArUco
                               board, with each view's fit and a coverage picture
    calibrate hand-eye         where the camera sits on the flange, from views of a fixed board and the
                               flange poses the robot reported, by every calibrateHandEye method
    calibrate check            the cell's reference marker seen through the camera and hand-eye
                               calibrations, as the controller checks it at Reset

Image distance and hand-eye work from files, or drive the robot of a cell.yaml (`--config`) and
save what they captured in the same form (`--save DIR`), so that a run can be solved again.
"""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path

import cv2

from cell.calibration import check_reference
from cell.cli.arguments import int_pair, point_mm, read_image
from cell.config import CellConfig, load_cell, load_hand_eye, save_hand_eye
from cell.robot_calibration import Capture, along_axis, around_board, cell_devices, start_pose
from vision.camera import CameraModel
from vision.camera_calibration import Board, View, calibrate, coverage_picture
from vision.config import load_camera, save_camera
from vision.errors import CalibrationError
from vision.geometry import pose_transform, transform_pose
from vision.hand_eye import board_pose, solve
from vision.image_distance import central_square_px, image_distance, z_check


def _cols_by_rows(text: str) -> tuple[int, int]:
    return int_pair(text, "COLSxROWS")


def _shot(text: str) -> tuple[Path, float]:
    path, _, z = text.rpartition("=")
    try:
        return Path(path), float(z)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected IMAGE=Z_MM, got {text!r}") from None


def _listing(listing: Path, numbers: tuple[str, ...]) -> Iterator[tuple[Path, list[float]]]:
    """The rows of a CSV with the columns image and `numbers`: the image's path (relative to the CSV) and
    the numbers."""
    if not listing.is_file():
        raise CalibrationError(f"{listing}: no such file")
    with listing.open(newline="") as file:
        reader = csv.DictReader(file)
        if reader.fieldnames is None or not {"image", *numbers} <= set(reader.fieldnames):
            raise CalibrationError(
                f"{listing}: expected the columns image and {', '.join(numbers)}, got {reader.fieldnames}"
            )
        for line, row in enumerate(reader, start=2):
            try:
                values = [float(row[name]) for name in numbers]
            except (TypeError, ValueError):
                raise CalibrationError(
                    f"{listing}: line {line}: {', '.join(numbers)} must be numbers, got "
                    f"{[row[name] for name in numbers]}"
                ) from None
            yield listing.parent / row["image"], values


def _save(
    folder: Path, captures: list[Capture], columns: tuple[str, ...], rows: list[list[float]], listing: str
) -> Path:
    """The captures as PNG files with a CSV of `columns` beside them: what the file form of the command reads."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / listing
    with path.open("w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(["image", *columns])
        for capture, row in zip(captures, rows, strict=True):
            if not cv2.imwrite(str(folder / f"{capture.name}.png"), capture.image):
                raise CalibrationError(f"{folder / capture.name}.png: could not be written")
            writer.writerow([f"{capture.name}.png", *(f"{v:.6f}" for v in row)])
    return path


def _image_distance(args: argparse.Namespace) -> int:
    if args.config is not None:
        if args.shots or args.list:
            raise CalibrationError("give images (IMAGE=Z_MM, --list) or --config to drive the robot, not both")
        if args.images < 2 or not args.step_mm > 0 or (args.from_mm is not None and not args.from_mm > 0):
            raise CalibrationError(
                f"--images must be at least 2 and --step-mm and --from-mm positive, got {args.images}, "
                f"{args.step_mm:g} and {args.from_mm}"
            )
        if args.from_mm is not None and args.look_at is None:
            raise CalibrationError("--from-mm goes with --look-at: without it the run starts where the arm stands")
        config = load_cell(args.config)
        with cell_devices(config) as station:
            start = start_pose(station, args.look_at, args.from_mm or config.file.capture.second_distance_mm)
            shots = along_axis(station, start, args.step_mm, args.images)
        names, images, z = [c.name for c, _ in shots], [c.image for c, _ in shots], [t for _, t in shots]
        if args.save:
            print(
                f"captures saved: {_save(args.save, [c for c, _ in shots], ('z_mm',), [[t] for t in z], 'shots.csv')}"
            )
    else:
        listed = list(args.shots) + ([(path, z) for path, (z,) in _listing(args.list, ("z_mm",))] if args.list else [])
        if not listed:
            raise CalibrationError(
                "no images: give IMAGE=Z_MM arguments, --list FILE.csv, or --config cell.yaml to drive the robot"
            )
        names, images, z = (
            [str(p) for p, _ in listed],
            [read_image(p, cv2.IMREAD_GRAYSCALE) for p, _ in listed],
            [v for _, v in listed],
        )
        config = None
    camera = _camera_model(args, config)
    fx = float(camera.camera_matrix[0, 0]) if camera is not None else None
    sizes = [central_square_px(image, args.pattern, name) for name, image in zip(names, images, strict=True)]
    found = image_distance(z, sizes, args.square_mm, args.dz_mm, args.pairs)
    check = z_check(fx, args.square_mm, z, sizes) if fx is not None else None
    if args.json:
        print(
            json.dumps(
                {
                    **asdict(found),
                    "half_width_px": found.half_width_px,
                    "squares_px": dict(zip(names, sizes, strict=True)),
                    "z_check": None
                    if check is None
                    else {**asdict(check), "fx_px": fx, "worst_mm": check.worst_mm, "rms_mm": check.rms_mm},
                },
                indent=1,
            )
        )
        return 0
    print(
        f"image distance i = {found.i_px:.1f} px, 95 % interval {found.low_px:.1f} - {found.high_px:.1f} px "
        f"(+-{found.half_width_px:.1f}), from {found.pairs} pairs of images {found.dz_mm:g} mm apart"
    )
    print(
        f"single estimates: sd {found.sd_px:.1f} px; the board {min(found.board_mm):.1f} - {max(found.board_mm):.1f} "
        "mm "
        "from the lens centre at the pairs' far images (eq. 4.18)"
    )
    if check is None or fx is None:
        print("z check: give --camera CAM.yaml, whose fx it uses as the image distance")
        return 0
    print(f"i from motion is {100 * (found.i_px / fx - 1):+.2f} % off the camera file's fx ({fx:.1f} px)")
    print(
        f"z by scaling with fx (eq. 4.2) against the robot's travel, over {len(z)} images: the board "
        f"{check.z1_mm:.1f} mm from "
        f"the lens centre at the nearest; measured minus robot {check.rms_mm:.2f} mm RMS, {check.worst_mm:.2f} mm at "
        "worst"
    )
    return 0


def _image_distance_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="The image distance i from images of a chessboard taken while the "
        "camera moved along its axis (thesis 4.4; docs/calibration.md): from files, or by "
        "driving the robot of a cell.yaml.",
    )
    parser.add_argument(
        "shots",
        nargs="*",
        type=_shot,
        metavar="IMAGE=Z_MM",
        help="an image and the camera's position along its axis (larger: farther from the board)",
    )
    parser.add_argument("--list", type=Path, help="a CSV with the columns image and z_mm (paths relative to it)")
    parser.add_argument(
        "--pattern", type=_cols_by_rows, required=True, help="the board's inner corners, COLSxROWS (e.g. 9x6)"
    )
    parser.add_argument("--square-mm", type=float, required=True, help="the side of a square")
    parser.add_argument(
        "--dz-mm", type=float, default=100.0, help="the distance between the two images of a pair (default 100)"
    )
    parser.add_argument("--pairs", type=int, default=None, help="how many pairs (default: every pair dz apart)")
    parser.add_argument(
        "--camera",
        type=Path,
        help="the calibrated camera YAML, whose fx the z check uses (with --config: "
        "cell.yaml's camera_file by default)",
    )
    robot = parser.add_argument_group("driving the robot")
    robot.add_argument("--config", type=Path, help="the cell.yaml whose robot and camera to use")
    _look_at_option(robot)
    robot.add_argument(
        "--from-mm",
        type=float,
        default=None,
        help="with --look-at: the first image's distance (default: cell.yaml's second capture distance)",
    )
    robot.add_argument("--step-mm", type=float, default=10.0, help="between images along the axis (default 10)")
    robot.add_argument("--images", type=int, default=30, help="how many (default 30: 290 mm of travel at 10 mm)")
    robot.add_argument("--save", type=Path, help="keep the images and shots.csv (the --list form) in this folder")
    parser.add_argument("--json", action="store_true")
    return _image_distance(parser.parse_args(argv))


def _camera(args: argparse.Namespace) -> int:
    board = _board(args)
    views, not_found, size = [], [], None
    for path in args.images:
        image = read_image(path, cv2.IMREAD_GRAYSCALE)
        if size is None:
            size = (image.shape[1], image.shape[0])
        elif (image.shape[1], image.shape[0]) != size:
            raise CalibrationError(
                f"{path}: {image.shape[1]}x{image.shape[0]} px, the first image was {size[0]}x{size[1]}"
            )
        try:
            views.append(View(str(path), *board.detect(image, str(path))))
        except CalibrationError as error:
            not_found.append(str(error))
    if size is None:
        raise CalibrationError("no images given")
    result = calibrate(views, size, args.pixel_um)
    save_camera(result.camera, args.output)
    if args.coverage:
        cv2.imwrite(str(args.coverage), coverage_picture(views, result))
    if args.json:
        print(
            json.dumps(
                {
                    "camera": str(args.output),
                    "rms_px": result.rms_px,
                    "coverage": result.coverage,
                    "fx_px": float(result.camera.camera_matrix[0, 0]),
                    "fy_px": float(result.camera.camera_matrix[1, 1]),
                    "views": [asdict(v) for v in result.views],
                    "not_found": not_found,
                },
                indent=1,
            )
        )
        return 0
    matrix = result.camera.camera_matrix
    print(
        f"camera written to {args.output}: fx {matrix[0, 0]:.1f} px, fy {matrix[1, 1]:.1f} px, "
        f"centre ({matrix[0, 2]:.1f}, {matrix[1, 2]:.1f}) px"
    )
    print(
        f"reprojection error {result.rms_px:.3f} px over {sum(v.used for v in result.views)} views; "
        f"the corners covered {100 * result.coverage:.0f} % of the image"
        + (f" (picture: {args.coverage})" if args.coverage else "")
    )
    for view in result.views:
        print(
            f"  {view.name}: {view.rms_px:.3f} px, {view.corners} corners"
            + ("" if view.used else f" SET ASIDE: {view.why}")
        )
    for line in not_found:
        print(f"  {line} (not used)")
    return 0


def _camera_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="The camera matrix and lens distortion from views of a calibration board (docs/calibration.md).",
    )
    parser.add_argument("images", nargs="+", type=Path)
    parser.add_argument(
        "-o", "--output", type=Path, required=True, help="the camera YAML to write (cell.yaml's camera_file)"
    )
    _board_options(parser)
    parser.add_argument(
        "--pixel-um", type=float, default=None, help="the sensor's pixel size, kept in the YAML for the optics"
    )
    parser.add_argument("--coverage", type=Path, default=None, help="write a PNG of where the corners were seen")
    parser.add_argument("--json", action="store_true")
    return _camera(parser.parse_args(argv))


POSE_COLUMNS = (
    "x_mm",
    "y_mm",
    "z_mm",
    "rx",
    "ry",
    "rz",
)  # the flange pose as the UR reports it (rotation vector in rad)


def _hand_eye(args: argparse.Namespace) -> int:
    if (args.config is None) == (args.poses is None):
        raise CalibrationError(
            "give --poses FILE.csv (images and flange poses on file) or --config cell.yaml (drive the robot)"
        )
    board = _board(args)
    if args.config is not None:
        if not (args.distance_mm > 0 and 0 < args.tilt_deg < 60):
            raise CalibrationError(
                f"--distance-mm must be positive and --tilt-deg between 0 and 60, got {args.distance_mm:g} "
                f"and {args.tilt_deg:g}"
            )
        config = load_cell(args.config)
        camera = _camera_model(args, config) or config.camera
        with cell_devices(config) as station:
            start = start_pose(station, args.look_at, args.distance_mm)
            captures, boards, unused = around_board(
                station, camera, board, start, args.distance_mm, args.tilt_deg, args.views
            )
        flanges, names = [c.T_base_flange for c in captures], [c.name for c in captures]
        if args.save:
            poses = [transform_pose(f).tolist() for f in flanges]
            print(f"captures saved: {_save(args.save, captures, POSE_COLUMNS, poses, 'poses.csv')}")
    else:
        given = _camera_model(args, None)
        if given is None:
            raise CalibrationError("--poses needs --camera: the calibrated camera YAML")
        camera = given
        flanges, boards, names, unused = [], [], [], []
        for path, pose in _listing(args.poses, POSE_COLUMNS):
            boards.append(board_pose(board, camera, read_image(path, cv2.IMREAD_GRAYSCALE), str(path)))
            flanges.append(pose_transform(pose))
            names.append(str(path))
    result = solve(flanges, boards)
    best = result.best
    save_hand_eye(
        best.T_flange_camera,
        args.output,
        f"by wicket-cell calibrate hand-eye ({best.method}; the board kept still to "
        f"{best.residual_mm:.2f} mm, {best.residual_deg:.3f} deg)",
    )
    if args.json:
        print(
            json.dumps(
                {
                    "hand_eye": str(args.output),
                    "best": result.best.method,
                    "views": names,
                    "unused": unused,
                    "fits": [
                        {
                            "method": f.method,
                            "T_flange_camera": f.T_flange_camera.tolist(),
                            "residual_mm": f.residual_mm,
                            "residual_deg": f.residual_deg,
                        }
                        for f in result.fits
                    ],
                    "failed": result.failed,
                },
                indent=1,
            )
        )
        return 0
    T = result.best.T_flange_camera
    print(f"hand-eye written to {args.output} ({result.best.method}), from {len(names)} views:")
    print(f"  camera in the flange frame: ({T[0, 3]:.2f}, {T[1, 3]:.2f}, {T[2, 3]:.2f}) mm")
    for fit in result.fits:
        x, y, z = fit.T_flange_camera[:3, 3]
        print(
            f"  {fit.method:<10} ({x:8.2f}, {y:8.2f}, {z:8.2f}) mm  the board still to {fit.residual_mm:.3f} mm, "
            f"{fit.residual_deg:.4f} deg"
        )
    for method, why in result.failed.items():
        print(f"  {method:<10} failed: {why}")
    for line in unused:
        print(f"  {line} (not used)")
    return 0


def _board(args: argparse.Namespace) -> Board:
    return Board(args.board, args.squares, args.square_mm, args.marker_mm or 0.0, args.dictionary)


def _camera_model(args: argparse.Namespace, config: CellConfig | None) -> CameraModel | None:
    """--camera, else cell.yaml's camera when driving the robot, else none."""
    if args.camera:
        return load_camera(args.camera)
    return config.camera if config is not None else None


def _board_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--board", choices=("chessboard", "charuco"), default="chessboard")
    parser.add_argument(
        "--squares", type=_cols_by_rows, required=True, help="squares across and down, COLSxROWS (e.g. 10x7)"
    )
    parser.add_argument("--square-mm", type=float, required=True)
    parser.add_argument("--marker-mm", type=float, default=None, help="ChArUco: the markers' side")
    parser.add_argument(
        "--dictionary", default="DICT_5X5_100", help="ChArUco: the markers' ArUco dictionary (default DICT_5X5_100)"
    )


def _hand_eye_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Where the camera sits on the flange, from views of a fixed board "
        "and the flange poses the robot reported (docs/calibration.md): from files, or by "
        "driving the robot of a cell.yaml around the board.",
    )
    parser.add_argument(
        "--poses",
        type=Path,
        help=f"a CSV with the columns image, {', '.join(POSE_COLUMNS)} (the flange pose, UR's rotation vector)",
    )
    parser.add_argument(
        "--camera", type=Path, help="the calibrated camera YAML (with --config: cell.yaml's camera_file by default)"
    )
    parser.add_argument(
        "-o", "--output", type=Path, required=True, help="the hand-eye YAML to write (cell.yaml's hand_eye_file)"
    )
    _board_options(parser)
    robot = parser.add_argument_group("driving the robot")
    robot.add_argument(
        "--config",
        type=Path,
        help="the cell.yaml whose robot and camera to use; its hand-eye file plans the "
        "poses and need only be roughly right",
    )
    _look_at_option(robot)
    robot.add_argument(
        "--distance-mm", type=float, default=300.0, help="from the camera to the board's middle (default 300)"
    )
    robot.add_argument(
        "--tilt-deg", type=float, default=25.0, help="the views tilt up to this off the board's normal (default 25)"
    )
    robot.add_argument("--views", type=int, default=12, help="how many poses around the board (default 12)")
    robot.add_argument("--save", type=Path, help="keep the images and poses.csv (the --poses form) in this folder")
    parser.add_argument("--json", action="store_true")
    return _hand_eye(parser.parse_args(argv))


def _check(args: argparse.Namespace) -> int:
    config: CellConfig = load_cell(args.config)
    if args.camera or args.hand_eye:  # a calibration tried before cell.yaml is pointed at it
        config = CellConfig(
            config.path,
            config.file,
            _camera_model(args, config) or config.camera,
            load_hand_eye(args.hand_eye) if args.hand_eye else config.T_tool_camera,
            config.recipes,
        )
    with cell_devices(config) as station:
        check = check_reference(station)
    if args.json:
        print(json.dumps({**asdict(check), "ok": check.ok}))
    else:
        print(("calibration ok: " if check.ok else "CALIBRATION OFF: ") + str(check))
    return 0 if check.ok else 1


def _check_command(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Look at the cell's reference marker from cell.yaml's second "
        "capture distance and say how far from where cell.yaml puts it the camera and "
        "hand-eye calibrations see it: the check the controller runs at Reset. Exit 1 "
        "when it is beyond the marker's tolerances.",
    )
    parser.add_argument(
        "--config", type=Path, required=True, help="the cell.yaml (its robot, camera and reference marker)"
    )
    parser.add_argument("--camera", type=Path, help="check this camera YAML instead of cell.yaml's camera_file")
    parser.add_argument("--hand-eye", type=Path, help="check this hand-eye YAML instead of cell.yaml's hand_eye_file")
    parser.add_argument("--json", action="store_true")
    return _check(parser.parse_args(argv))


COMMANDS = {
    "image-distance": _image_distance_command,
    "camera": _camera_command,
    "hand-eye": _hand_eye_command,
    "check": _check_command,
}


def main(argv: list[str], prog: str) -> int:
    return COMMANDS[prog.split()[-1]](argv, prog)


def _look_at_option(robot: argparse._ArgumentGroup) -> None:
    robot.add_argument(
        "--look-at",
        type=point_mm,
        metavar="X,Y,Z",
        help="the board's middle in the pallet frame, mm: start "
        "straight above it (default: start where the arm stands, the camera over the board; lifted to "
        "transit height first if below it)",
    )
