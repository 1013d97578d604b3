"""The twin camera's renderer in a process of its own, scheduled after the device simulators.

A render takes the better part of a second of CPU (seconds on a slow or busy machine). Run in the
process of the device simulators, it would hold the interpreter from the UR controller's 2 ms
cycle, the RTDE stream and the camera's control channel; a real camera, controller and PLC never
stall because light takes long to compute. Here it only makes the frame come later.

The pallet travels with the first render after it changed (its version number tells the worker
whether it has it), so handing over a new pallet never waits for a render in progress.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from dataclasses import replace
from multiprocessing.connection import Connection

import numpy as np

from simulators.scene.render import Nuisances, Optics, Renderer
from simulators.scene.world import Pallet
from vision.camera import CameraModel
from vision.geometry import Array

NICENESS_BELOW = (
    5  # after the world's process that starts it (the PLC, the camera's shutter): the frame may wait, they may not
)
REFERENCE_EXPOSURE_US = 10_000  # the renderer's exposure 1.0
DARK = 0.04  # share of the ring light's illumination that ambient light gives when the light is off
RENDERERS_KEPT = 4  # one per exposure scale seen lately (each keeps its bag textures)
CLOSE_WAIT_S = 5.0


def gain_factor(gain: float) -> float:
    """The camera's GainRaw (0-10) read as decibels of amplification."""
    return float(10.0 ** (gain / 20.0))


def exposure_scale(exposure_us: float, gain: float, light: bool) -> float:
    """How much light a frame gathers against the renderer's exposure 1.0: exposure time, gain, ring light."""
    return exposure_us / REFERENCE_EXPOSURE_US * gain_factor(gain) * (1.0 if light else DARK)


def _serve(connection: Connection, camera: CameraModel, optics: Optics, nuisances: Nuisances) -> None:
    """The worker: render each request on the pallet of the version it names."""
    os.nice(NICENESS_BELOW)
    pallet: Pallet | None = None
    version = -1
    renderers: dict[float, Renderer] = {}
    while True:
        request = connection.recv()
        if request is None:
            return
        request_version, sent_pallet, T_pallet_camera, exposure_scale = request
        if sent_pallet is not None:
            pallet, version = sent_pallet, request_version
        try:
            if pallet is None or version != request_version:
                raise RuntimeError(f"pallet version {request_version} was never sent (have {version})")
            renderer = renderers.get(exposure_scale)
            if renderer is None:
                if len(renderers) >= RENDERERS_KEPT:
                    renderers.clear()
                scaled = replace(nuisances, exposure=nuisances.exposure * exposure_scale)
                renderer = renderers[exposure_scale] = Renderer(camera, optics, scaled)
            connection.send(("image", renderer.render(pallet, T_pallet_camera, seed=0).image))
        except Exception as error:  # the caller raises it; the worker serves on
            connection.send(("error", repr(error)))


class RenderProcess:
    """Renders frames in a child process; `render` blocks its caller (only) until the image is back."""

    def __init__(self, camera: CameraModel, optics: Optics, nuisances: Nuisances, pallet: Pallet) -> None:
        context = multiprocessing.get_context("spawn")  # no fork of a process with running threads
        self._connection, child = context.Pipe()
        self._process = context.Process(
            target=_serve, args=(child, camera, optics, nuisances), name="twin-renderer", daemon=True
        )
        self._process.start()
        child.close()
        self._lock = threading.Lock()  # one request in flight
        self._pallet = pallet
        self._version = 0
        self._worker_version = -1

    @property
    def pid(self) -> int | None:
        return self._process.pid

    def set_pallet(self, pallet: Pallet) -> None:
        """The scene changed; never waits."""
        self._pallet = pallet
        self._version += 1

    def render(self, T_pallet_camera: Array, exposure_scale: float) -> np.ndarray:
        """The image of the current pallet from this pose, at this exposure (1.0: the reference)."""
        with self._lock:
            pallet, version = self._pallet, self._version
            sent = pallet if version != self._worker_version else None
            self._connection.send((version, sent, np.asarray(T_pallet_camera, dtype=float), float(exposure_scale)))
            kind, payload = self._connection.recv()
            self._worker_version = version
        if kind == "error":
            raise RuntimeError(f"the twin's renderer failed: {payload}")
        return payload

    def close(self) -> None:
        """Stop the worker by its PID; killed if it does not end in time."""
        try:
            self._connection.send(None)
        except OSError:
            pass
        self._process.join(CLOSE_WAIT_S)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(CLOSE_WAIT_S)
        self._connection.close()
