"""Pictures of what the vision found, for a person to check (drawing only; no file I/O)."""

from __future__ import annotations

import cv2
import numpy as np

from vision.camera import CameraModel
from vision.geometry import apply_transform
from vision.markers import MarkerDetection
from vision.pins import PinMeasurement
from vision.recipes import Recipe
from vision.teach import TaughtView
from vision.wickets import WicketSearch

GREEN, RED, BLUE, YELLOW, MAGENTA = (60, 200, 60), (40, 40, 230), (230, 120, 40), (0, 220, 230), (220, 60, 220)


def _pt(p: np.ndarray) -> tuple[int, int]:
    return int(round(p[0] * 4)), int(round(p[1] * 4))


def _draw_pin(picture: np.ndarray, camera: CameraModel, pin: PinMeasurement, label: str) -> None:
    e = pin.ellipse_px
    cv2.ellipse(picture, ((e.center[0], e.center[1]), (e.axes[0], e.axes[1]), e.angle_deg), GREEN, 2, cv2.LINE_AA)
    top = camera.project(pin.top_center_mm)[0]
    grip = camera.project(pin.grip_point_mm)[0]
    cv2.line(picture, _pt(top), _pt(grip), YELLOW, 2, cv2.LINE_AA, shift=2)
    cv2.drawMarker(picture, (int(grip[0]), int(grip[1])), MAGENTA, cv2.MARKER_CROSS, 14, 2)
    cv2.putText(
        picture,
        f"{label} {pin.theta_deg:.1f}deg z{pin.top_center_mm[2]:.0f}",
        (int(top[0]) + 8, int(top[1]) - 8),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.5,
        GREEN,
        1,
        cv2.LINE_AA,
    )


def draw_pins(image: np.ndarray, camera: CameraModel, pins: list[PinMeasurement]) -> np.ndarray:
    picture = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for i, pin in enumerate(pins):
        _draw_pin(picture, camera, pin, f"pin {i}")
    return picture


def _draw_marker(picture: np.ndarray, marker: MarkerDetection) -> None:
    cv2.polylines(picture, [marker.corners_px.astype(np.int32)], True, BLUE, 2)
    c = marker.corners_px.mean(axis=0)
    cv2.putText(
        picture, f"id {marker.marker_id}", (int(c[0]) - 20, int(c[1]) - 30), cv2.FONT_HERSHEY_SIMPLEX, 0.6, BLUE, 2
    )


def draw_markers(image: np.ndarray, markers: list[MarkerDetection]) -> np.ndarray:
    picture = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for marker in markers:
        _draw_marker(picture, marker)
    return picture


def draw_search(image: np.ndarray, camera: CameraModel, search: WicketSearch) -> np.ndarray:
    picture = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for index, marker in enumerate(search.markers):
        _draw_marker(picture, marker)
        for region in search.regions.get(index, ()):
            cv2.polylines(picture, [region.polygon_px.astype(np.int32)], True, YELLOW, 1)
    for wicket in search.wickets:
        for label, pin in zip(("+a", "-a"), wicket.pins, strict=True):
            _draw_pin(picture, camera, pin, label)
        a, b = (camera.project(p.grip_point_mm)[0] for p in wicket.pins)
        cv2.line(picture, _pt(a), _pt(b), MAGENTA, 1, cv2.LINE_AA, shift=2)
        o = camera.project(wicket.grip.point_mm)[0]
        cv2.drawMarker(picture, (int(o[0]), int(o[1])), MAGENTA, cv2.MARKER_TILTED_CROSS, 18, 2)
    for item in search.incomplete:
        c = item.marker.corners_px.mean(axis=0)
        cv2.putText(
            picture,
            item.reason[:60],
            (int(c[0]) - 60, int(c[1]) + 40),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            RED,
            1,
            cv2.LINE_AA,
        )
    return picture


def draw_taught(image: np.ndarray, camera: CameraModel, view: TaughtView, recipe: Recipe) -> np.ndarray:
    """One view of a teach: the marker and its frame (x, y), the pins found, and a and b as measured
    along the frame's axes at the pins' height."""
    picture = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    marker = view.marker
    _draw_marker(picture, marker)
    pins = recipe.pins

    def at(x: float, y: float, z: float) -> tuple[int, int]:
        return _pt(camera.project(apply_transform(marker.T_camera_marker, np.array([x, y, z])))[0])

    for end, colour, name in (((50.0, 0.0, 0.0), RED, "x"), ((0.0, 50.0, 0.0), GREEN, "y")):
        cv2.arrowedLine(picture, at(0, 0, 0), at(*end), colour, 2, cv2.LINE_AA, shift=2, tipLength=0.2)
        tip = at(*end)
        cv2.putText(picture, name, (tip[0] // 4 + 4, tip[1] // 4 - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.6, colour, 2)
    for side, label, pin in zip((+1, -1), ("+a", "-a"), view.pins, strict=True):
        _draw_pin(picture, camera, pin, label)
        foot, corner = at(0, 0, pins.height_mm), at(side * pins.a_mm, 0, pins.height_mm)
        cv2.line(picture, foot, corner, YELLOW, 1, cv2.LINE_AA, shift=2)
        cv2.line(picture, corner, at(side * pins.a_mm, -pins.b_mm, pins.height_mm), MAGENTA, 1, cv2.LINE_AA, shift=2)
    middle = at(pins.a_mm / 2, 0, pins.height_mm)
    cv2.putText(
        picture,
        f"a {pins.a_mm:.1f}  b {pins.b_mm:.1f}  height {pins.height_mm:.1f} mm",
        (middle[0] // 4 - 60, middle[1] // 4 + 40),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.6,
        YELLOW,
        2,
        cv2.LINE_AA,
    )
    return picture
