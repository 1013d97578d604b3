"""The calibrations the robot drives (docs/calibration.md): the camera moved along its own axis over a
chessboard (the image distance, thesis 4.4), and around a board, turning (the hand-eye transform).

The moves are the cell's own (cell/motion.py: the working configuration, the walls checked); each capture is
taken at rest, with the flange pose read then. Where to go is planned with the hand-eye transform
of cell.yaml, which need only be roughly right (a few mm, a few degrees): what is measured comes
from the images and the poses read, never from the plan. The mathematics is vision's.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import structlog

from cell.captures import CaptureStation, configure_camera
from cell.config import CellConfig
from cell.devices import camera_of, robot_of
from cell.motion import Motion
from cell.pick import pin_gripper
from drivers.errors import CommandRefused
from vision.camera import CameraModel
from vision.camera_calibration import Board
from vision.errors import CalibrationError
from vision.geometry import Array, look_at, make_transform
from vision.hand_eye import board_pose, poses_around

log = structlog.get_logger("cell.robot_calibration")


@dataclass(frozen=True)
class Capture:
    name: str
    image: np.ndarray
    T_base_flange: Array  # read at rest, at the exposure


@contextmanager
def cell_devices(config: CellConfig) -> Iterator[CaptureStation]:
    """The robot and the camera of cell.yaml, connected, the camera set up as for production and the arm
    backed out to transit height; the PLC is not asked (the cell's daemon must not be running)."""
    robot, camera = robot_of(config), camera_of(config)
    try:
        robot.connect()
        camera.open()
        configure_camera(camera, config)
        motion = Motion(config, robot)
        if any(held := pin_gripper(config, robot).holding()):
            raise CommandRefused(
                "gripper", f"the finger sensors show something held {held}: take it out before calibrating"
            )
        motion.back_out()
        motion.payload(0.0)
        yield CaptureStation(config, motion, camera)
    finally:
        camera.close()
        robot.close()


def start_pose(station: CaptureStation, look_at_mm: Array | None, distance_mm: float) -> Array:
    """The flange pose to start from: straight above `look_at_mm` (pallet frame) at `distance_mm`, looking
    down, or where the arm stands now (lifted to transit height if it stood below)."""
    if look_at_mm is None:
        return station.motion.robot.tcp_pose()
    point = np.asarray(look_at_mm, dtype=float)
    return station.flange_for(look_at(point + [0.0, 0.0, distance_mm], point))


def along_axis(station: CaptureStation, start: Array, step_mm: float, count: int) -> list[tuple[Capture, float]]:
    """`count` captures `step_mm` apart, the camera moving away from the board along its axis from
    `start`; each with the camera's travel along that axis since the first, as the robot read it."""
    T_tool_camera = station.config.T_tool_camera
    axis = (start @ T_tool_camera)[:3, 2]  # the camera looks along its z
    shots: list[tuple[Capture, float]] = []
    first: Array | None = None
    for k in range(count):
        pose = start.copy()
        pose[:3, 3] -= k * step_mm * axis
        image, read = station.shoot_at(pose)
        camera_at = (read @ T_tool_camera)[:3, 3]
        first = camera_at if first is None else first
        travel = float(-(camera_at - first) @ axis)
        shots.append((Capture(f"axis-{k:02d}", image, read), travel))
        log.info("calibration_capture", name=f"axis-{k:02d}", of=count, travel_mm=round(travel, 2))
    return shots


def around_board(
    station: CaptureStation,
    camera: CameraModel,
    board: Board,
    start: Array,
    distance_mm: float,
    tilt_deg: float,
    count: int,
) -> tuple[list[Capture], list[Array], list[str]]:
    """Find the board from `start`, then look at its middle from `count` poses around it (vision.hand_eye.
    poses_around, planned with cell.yaml's hand-eye transform); the captures in which the board was
    found, its pose in each (solved with `camera`), and why the others were not used."""
    T_tool_camera = station.config.T_tool_camera
    image, read = station.shoot_at(start)
    try:
        seen = board_pose(board, camera, image, "the first view")
    except CalibrationError as error:
        raise CalibrationError(
            f"{error}: the board must be in view from the start pose (--look-at, or jog the arm over it)"
        ) from None
    T_base_middle = read @ T_tool_camera @ seen @ make_transform(np.eye(3), board.centre_mm)
    captures, boards, unused = [], [], []
    for k, pose in enumerate(poses_around(T_base_middle, T_tool_camera, distance_mm, tilt_deg, count)):
        name = f"around-{k:02d}"
        try:
            image, read = station.shoot_at(pose)
            boards.append(board_pose(board, camera, image, name))
        except (CalibrationError, CommandRefused) as error:
            unused.append(f"{name}: {error}")
            log.warning("calibration_view_unused", name=name, why=str(error))
            continue
        captures.append(Capture(name, image, read))
        log.info("calibration_capture", name=name, of=count)
    return captures, boards, unused
