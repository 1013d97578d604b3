"""Captures: the camera moved there, the arm at rest, the image lit by the ring light and taken with
the pose read at that moment; a capture that timed out taken once more. Each capture is judged as a
`Shot` for the journal, the folder of failed captures and the reports.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import TypeVar

import numpy as np
import structlog

from cell.config import CellConfig
from cell.motion import Motion, Unreachable
from drivers.camera import Camera, CameraSettings, RingLight
from drivers.errors import CommandRefused, DeviceTimeout
from vision.geometry import Array, invert_transform

log = structlog.get_logger("cell.captures")
T = TypeVar("T")
CAMERA_RETRIES = 1  # a capture that timed out is taken once more before the cell holds


class ShotKind(StrEnum):
    """What a capture is taken for: the first word of its name (the journal keeps the name)."""

    OVERVIEW = "overview"  # the shots over the pallet, and their re-shoots
    WICKET = "wicket"  # the close-ups of one wicket's pins
    REFERENCE = "reference"  # the calibration check's marker

    @classmethod
    def of(cls, name: str) -> ShotKind | None:
        word = name.split("-", 1)[0]
        return cls(word) if word in cls._value2member_map_ else None


@dataclass(frozen=True)
class Shot:
    """One capture as the cycle judged it: for the journal, the folder of failed captures and reports."""

    name: str  # what it was taken for: overview-2, wicket-pinA-1, reference, ...
    T_pallet_camera: Array  # where it was taken from, read at the exposure
    result: str  # what the vision made of it
    failed: bool  # it did not give what it was taken for
    annotate: Callable[[], np.ndarray]  # the image with what the vision found drawn in (drawn when asked for)


Keep = Callable[[Shot], None]  # hears of every capture


def configure_camera(camera: Camera, config: CellConfig) -> None:
    """The capture settings of cell.yaml, over the whole sensor the camera model describes."""
    c = config.file.capture
    width, height = config.camera.image_size
    camera.configure(CameraSettings(exposure_us=c.exposure_us, gain=c.gain, region=(0, 0, width, height)))


class CaptureStation:
    """The camera on the arm: where to put the flange for a view, and the captures taken from there."""

    def __init__(self, config: CellConfig, motion: Motion, camera: Camera, keep: Keep | None = None) -> None:
        self.config = config
        self.motion = motion
        self.camera = camera
        self.keep = keep
        self.light = RingLight(motion.robot, config.file.capture.light_output)
        self.captures = 0
        self.vision_s = 0.0  # computation time of the vision, for the cycle-time account

    def flange_for(self, T_pallet_camera: Array) -> Array:
        """The flange pose (base frame) that puts the camera there, by cell.yaml's hand-eye transform."""
        return self.config.T_base_pallet @ T_pallet_camera @ invert_transform(self.config.T_tool_camera)

    def capture_from(self, T_pallet_camera: Array) -> tuple[np.ndarray, Array]:
        """Move the camera there, wait for rest, capture lit; the image and the pose it was taken from."""
        image, T_base_flange = self.capture_at(self.flange_for(T_pallet_camera))
        return image, self.motion.T_pallet_base @ T_base_flange @ self.config.T_tool_camera

    def capture_at(self, T_base_flange: Array) -> tuple[np.ndarray, Array]:
        """Move the flange there, wait for rest, capture lit; the image and the flange pose read at rest.

        A capture that times out is taken again; a second timeout is the cell's to hold on."""
        self.motion.go_to(T_base_flange)
        steady = self.motion.robot.wait_steady(self.config.file.tolerances.steady_timeout_s)
        for attempt in range(CAMERA_RETRIES + 1):
            try:
                frame = self.light.capture(self.camera, self.config.file.capture.timeout_s)
                break
            except DeviceTimeout as error:
                if attempt == CAMERA_RETRIES:
                    raise
                log.warning("capture_retried", error=str(error))
        self.captures += 1
        return frame.image, steady.T_base_tool

    def shoot(self, T_pallet_camera: Array) -> tuple[np.ndarray, Array]:
        """A capture the cell cannot do without (an overview shot, the reference marker): a pose out
        of reach is the cell's configuration at fault, refused, not a wicket to skip."""
        try:
            return self.capture_from(T_pallet_camera)
        except Unreachable as error:
            raise CommandRefused(
                "robot", f"camera pose {np.round(T_pallet_camera[:3, 3]).tolist()} mm: {error}"
            ) from error

    def shoot_at(self, T_base_flange: Array) -> tuple[np.ndarray, Array]:
        """`shoot` by the flange pose (base frame): the calibrations, which do not trust the hand-eye transform."""
        try:
            return self.capture_at(T_base_flange)
        except Unreachable as error:
            raise CommandRefused(
                "robot", f"flange pose {np.round(T_base_flange[:3, 3]).tolist()} mm (base frame): {error}"
            ) from error

    def report(self, shot: Shot) -> None:
        if self.keep is not None:
            self.keep(shot)

    def timed(self, analyse: Callable[[], T]) -> T:
        """The vision's work on a capture, its time counted."""
        started = time.perf_counter()
        try:
            return analyse()
        finally:
            self.vision_s += time.perf_counter() - started
