"""The cell's `Camera` rendering the twin's world without GigE Vision: the twin camera's renderer (in its
process of its own, simulators/camera/render_process.py), exposed from the pose and light of the moment,
with the twin camera's exposure model. What only a GigE stream does (packets, resends, control taken
back) is the socket tier's to test (tests/test_gige.py).
"""

from __future__ import annotations

import atexit
import hashlib
import pickle
import time
from collections.abc import Callable

import numpy as np

from drivers.camera import CameraSettings, Frame
from drivers.errors import DeviceTimeout
from simulators.camera.render_process import RenderProcess, exposure_scale
from simulators.scene.render import Nuisances, Optics
from simulators.scene.world import Pallet
from vision.camera import CameraModel

Scene = Callable[[], tuple[np.ndarray, bool]]  # where the camera is, and whether the light is on


_RENDERERS: dict[bytes, RenderProcess] = {}


def _renderer(lens: bytes, model: CameraModel, optics: Optics, pallet: Pallet) -> RenderProcess:
    """One render process per camera and lens for all of this process's cameras: its start (the imports,
    the first frame's compilation) costs seconds, a scenario's frames not many more, and the light it
    computed for one scenario's scene and pose serves the next's (simulators/camera/render_process.py).
    It ends with this process: closed by its PID at exit, or ended as a daemonic child where multiprocessing
    runs this one."""
    renderer = _RENDERERS.get(lens)
    if renderer is None:
        renderer = _RENDERERS[lens] = RenderProcess(model, optics, Nuisances(), pallet)
        atexit.register(renderer.close)
    return renderer


class RenderedCamera:
    def __init__(self, model: CameraModel, optics: Optics, pallet: Pallet, scene: Scene, seed: int = 0) -> None:
        self.device = "rendered camera"
        self.scene = scene
        lens = hashlib.sha1(pickle.dumps((model, optics))).digest()  # the camera matrix too: a commissioned camera
        self._renderer = _renderer(lens, model, optics, pallet)
        self._renderer.set_pallet(pallet)
        self._settings = CameraSettings()
        self._lost_ratio = 0.0
        self._random = np.random.default_rng(seed)
        self.frames = 0
        self.lost = 0

    def open(self) -> None:
        pass

    def close(self) -> None:
        """The renderer stays for this process's next camera of the same lens (see _renderer)."""

    def configure(self, settings: CameraSettings) -> CameraSettings:
        self._settings = settings
        return settings

    def capture(self, timeout_s: float) -> Frame:
        """The frame of this moment. A frame lost on the way (the loss fault) is a timeout at once: the
        cell sees the error a real stream gives after `timeout_s`, without the wait."""
        if self._random.random() < self._lost_ratio:
            self.lost += 1
            raise DeviceTimeout(self.device, f"no complete frame within {timeout_s:g} s (its packets were lost)")
        T_pallet_camera, light = self.scene()
        s = self._settings
        scale = exposure_scale(s.exposure_us, s.gain, light)
        image = self._renderer.render(np.asarray(T_pallet_camera, dtype=float), scale)
        self.frames += 1
        return Frame(image, time.monotonic_ns(), s.exposure_us, s.gain, self.frames)

    def statistics(self) -> dict[str, int]:
        return {"frames": self.frames, "lost": self.lost}

    # ------------------------------------------------------------------ the world's side (Scenery)
    def set_pallet(self, pallet: Pallet) -> None:
        self._renderer.set_pallet(pallet)

    def render_spans(self) -> list[tuple[float, float]]:
        """When each of the latest frames' renders began and ended (wall clock): time a real camera does not take."""
        return list(self._renderer.spans)

    def set_lost_ratio(self, ratio: float) -> None:
        self._lost_ratio = float(ratio)
