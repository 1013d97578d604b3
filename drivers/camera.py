"""What the cell needs from a camera: the `Camera` Protocol, its settings and its frames."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from drivers.robot import Robot


@dataclass(frozen=True)
class CameraSettings:
    exposure_us: float = 10_000.0
    gain: float = 0.0
    region: tuple[int, int, int, int] | None = None  # x, y, width, height; None = the whole sensor
    pixel_format: str = "Mono8"  # Mono8 or Mono16
    trigger: str = "software"  # software: one frame per capture(); free: the camera runs on its own


@dataclass(frozen=True)
class Frame:
    image: np.ndarray = field(repr=False)  # height x width, uint8 (Mono8) or uint16 (Mono16)
    timestamp_ns: int  # the camera's clock, or the host's where the camera has none
    exposure_us: float
    gain: float
    frame_id: int


class Camera(Protocol):
    def open(self) -> None: ...

    def configure(self, settings: CameraSettings) -> CameraSettings: ...

    def capture(self, timeout_s: float) -> Frame: ...

    def statistics(self) -> dict[str, int]: ...

    def close(self) -> None: ...


class RingLight:
    """The ring light around the lens, on one of the arm's digital outputs: on for captures only."""

    def __init__(self, robot: Robot, output: int) -> None:
        self.robot = robot
        self.output = output

    def capture(self, camera: Camera, timeout_s: float) -> Frame:
        """One frame with the light on; the light is off again afterwards, whatever happened."""
        self.robot.set_digital_output(self.output, True)
        try:
            return camera.capture(timeout_s)
        finally:
            self.robot.set_digital_output(self.output, False)
