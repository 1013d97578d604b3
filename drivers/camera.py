"""What the cell needs from a camera: the `Camera` Protocol, its settings and its frames."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from drivers.errors import DeviceTimeout
from drivers.robot import Robot

LIGHT_POLL_S = 0.002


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

    def __init__(self, robot: Robot, output: int, on_timeout_s: float = 0.5) -> None:
        self.robot = robot
        self.output = output
        self.on_timeout_s = on_timeout_s

    def capture(self, camera: Camera, timeout_s: float) -> Frame:
        """One frame with the light on; the light is off again afterwards, whatever happened.

        The trigger waits until the controller reports the output set: asking for it is not enough,
        the trigger can reach the camera before the controller has switched the light."""
        self.robot.set_digital_output(self.output, True)
        try:
            deadline = time.monotonic() + self.on_timeout_s
            while not self.robot.digital_output(self.output):
                if time.monotonic() > deadline:
                    raise DeviceTimeout(
                        "ring light", f"digital output {self.output} not on after {self.on_timeout_s:g} s"
                    )
                time.sleep(LIGHT_POLL_S)
            return camera.capture(timeout_s)
        finally:
            self.robot.set_digital_output(self.output, False)
