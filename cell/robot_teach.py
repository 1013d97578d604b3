"""Teaching a wicket type with the robot (`recipe teach --config`, docs/recipes.md): the camera looks at
the one wicket an integrator laid at cell.yaml's teach place from several poses around it, so that the
views are not all alike and the teach's spreads mean something.

The first view, straight above the teach place, finds the wicket; the views around the middle of its
pins follow (vision.hand_eye.poses_around: tilted all round and rolled about the view). Where to go is
planned with cell.yaml's hand-eye transform, which need only be roughly right: every value taught comes
from the images (the marker frame and the pins, vision/teach.py), none from the poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import structlog

from cell.captures import CaptureStation
from cell.config import CellConfig, Teach
from cell.robot_calibration import Capture
from drivers.errors import CommandRefused
from vision.errors import ConfigError, VisionError
from vision.geometry import apply_transform, look_at, make_transform
from vision.hand_eye import poses_around
from vision.recipes import MarkerSpec, PinSpec, WicketSize
from vision.teach import TaughtView, teach_view

log = structlog.get_logger("cell.robot_teach")

# The views turn about their axis from -20 to +20 deg, so that the marker's edges and the pins' rims cross
# the sensor's pixel rows in other directions in each (what a view only tilted, not turned, repeats).
ROLL_DEG = 20.0

FIRST_VIEW = "over-teach-place"


@dataclass(frozen=True)
class TeachViews:
    captures: list[Capture]  # the views taught from, in order
    views: list[TaughtView]
    unreachable: list[str]  # the planned views the arm could not take, and why


def teach_place(config: CellConfig) -> Teach:
    """cell.yaml's teach section, or a ConfigError saying what it needs (checked before the arm moves)."""
    if config.file.teach is None:
        raise ConfigError(
            str(config.path), "teach", "a teach section: look_at_mm [x, y, z], where the wicket to teach from is laid"
        )
    return config.file.teach


def views_around_wicket(
    station: CaptureStation, marker: MarkerSpec, pin: PinSpec, wicket: WicketSize, count: int
) -> TeachViews:
    """Find the wicket from straight above cell.yaml's teach place, then measure it from `count` views around
    the middle of its pins; a VisionError naming the view when one shows no wicket to teach from (the
    marker missing or twice, a pin missing or ambiguous, a top of another size)."""
    config = station.config
    teach = teach_place(config)
    distance = teach.distance_mm or config.file.capture.first_distance_mm
    point = np.asarray(teach.look_at_mm, dtype=float)
    image, read = station.shoot_at(station.flange_for(look_at(point + [0.0, 0.0, distance], point)))
    try:
        first = teach_view(image, config.camera, marker, pin, wicket, FIRST_VIEW)
    except VisionError as error:
        raise VisionError(
            f"{error}: lay one wicket of the type at the teach place, cell.yaml's teach.look_at_mm "
            f"{list(teach.look_at_mm)} (pallet frame)"
        ) from None
    T_base_camera = read @ config.T_tool_camera
    middle = apply_transform(first.marker.T_camera_marker, np.mean(first.tops_mm, axis=0))
    # the views' frame: the first camera's axes (z down, into the wicket) at the pins' middle
    T_base_middle = make_transform(T_base_camera[:3, :3], apply_transform(T_base_camera, middle))
    captures: list[Capture] = []
    views: list[TaughtView] = []
    unreachable: list[str] = []
    rolls = np.linspace(-ROLL_DEG, ROLL_DEG, count).tolist()
    for k, pose in enumerate(poses_around(T_base_middle, config.T_tool_camera, distance, teach.tilt_deg, count, rolls)):
        name = f"teach-{k:02d}"
        try:
            image, read = station.shoot_at(pose)
        except CommandRefused as error:
            unreachable.append(f"{name}: {error}")
            log.warning("teach_view_unreachable", name=name, why=str(error))
            continue
        views.append(teach_view(image, config.camera, marker, pin, wicket, name))
        captures.append(Capture(name, image, read))
        log.info("teach_capture", name=name, of=count, **{k: round(v, 2) for k, v in views[-1].values.items()})
    return TeachViews(captures, views, unreachable)
