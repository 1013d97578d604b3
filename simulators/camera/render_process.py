"""The twin camera's renderer in a process of its own, scheduled after the device simulators.

A render takes the better part of a second of CPU (seconds on a slow or busy machine). Run in the
process of the device simulators, it would hold the interpreter from the UR controller's 2 ms
cycle, the RTDE stream and the camera's control channel; a real camera, controller and PLC never
stall because light takes long to compute. Here it only makes the frame come later.

The pallet travels with the first render after it changed (its digest tells the worker whether it has
it), so handing over a new pallet never waits for a render in progress. The light of a scene and pose
is computed once; every frame gets its own sensor noise.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import pickle
import threading
import time
from collections import OrderedDict, deque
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
RENDERERS_KEPT = 4  # one per exposure scale seen lately
SPANS_KEPT = 10_000  # renders whose time the benches take out of the cycle (a real camera's frame is 36 ms)
RADIANCE_KEPT = 24  # the light of the latest scenes and poses (some 8 MB each): a re-shoot computes no light again
CLOSE_WAIT_S = 5.0


def gain_factor(gain: float) -> float:
    """The camera's GainRaw (0-10) read as decibels of amplification."""
    return float(10.0 ** (gain / 20.0))


def exposure_scale(exposure_us: float, gain: float, light: bool) -> float:
    """How much light a frame gathers against the renderer's exposure 1.0: exposure time, gain, ring light."""
    return exposure_us / REFERENCE_EXPOSURE_US * gain_factor(gain) * (1.0 if light else DARK)


def _serve(connection: Connection, camera: CameraModel, optics: Optics, nuisances: Nuisances) -> None:
    """The worker: each request's light computed once per scene and pose (kept for the next exposure from
    there), and exposed with sensor noise drawn afresh for every frame, as a real sensor's is."""
    os.nice(NICENESS_BELOW)
    pallets: dict[bytes, Pallet] = {}
    renderer = Renderer(camera, optics, nuisances)
    light: OrderedDict[tuple[bytes, bytes], np.ndarray] = OrderedDict()
    exposures: dict[float, Renderer] = {}
    while True:
        request = connection.recv()
        if request is None:
            return
        digest, sent_pallet, T_pallet_camera, scale, noise_seed = request
        if sent_pallet is not None:
            pallets = {digest: sent_pallet}
        try:
            pallet = pallets.get(digest)
            if pallet is None:
                raise RuntimeError("a pallet was asked for that was never sent")
            key = (digest, np.asarray(T_pallet_camera, dtype=float).tobytes())
            radiance = light.get(key)
            if radiance is None:
                radiance = light[key] = renderer.radiance(pallet, T_pallet_camera)[0]
                while len(light) > RADIANCE_KEPT:
                    light.popitem(last=False)
            exposed = exposures.get(scale)
            if exposed is None:
                if len(exposures) >= RENDERERS_KEPT:
                    exposures.clear()
                exposed = exposures[scale] = Renderer(
                    camera, optics, replace(nuisances, exposure=nuisances.exposure * scale)
                )
            connection.send(("image", exposed.expose(radiance, pallet.seed, noise_seed)))
        except Exception as error:  # the caller raises it; the worker serves on
            connection.send(("error", repr(error)))


def pallet_digest(pallet: Pallet) -> bytes:
    """What names a scene: the same pallet (wickets, markers, boards) gives the same digest."""
    return hashlib.sha1(pickle.dumps(pallet)).digest()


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
        self._pallet, self._digest = pallet, pallet_digest(pallet)
        self._worker_digest = b""
        self._shots = 0  # every frame's noise is drawn from its own seed
        self.spans: deque[tuple[float, float]] = deque(maxlen=SPANS_KEPT)  # when each render began and ended

    @property
    def pid(self) -> int | None:
        return self._process.pid

    def set_pallet(self, pallet: Pallet) -> None:
        """The scene changed; never waits."""
        digest = pallet_digest(pallet)
        with self._lock:
            self._pallet, self._digest = pallet, digest

    def render(self, T_pallet_camera: Array, exposure_scale: float) -> np.ndarray:
        """The image of the current pallet from this pose, at this exposure (1.0: the reference), with
        its own noise."""
        started = time.monotonic()
        with self._lock:
            pallet, digest = self._pallet, self._digest
            sent = pallet if digest != self._worker_digest else None
            self._shots += 1
            request = (digest, sent, np.asarray(T_pallet_camera, dtype=float), float(exposure_scale), self._shots)
            self._connection.send(request)
            kind, payload = self._connection.recv()
            self._worker_digest = digest
            self.spans.append((started, time.monotonic()))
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
