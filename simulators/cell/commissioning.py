"""The errors a commissioned cell really carries against its own files, drawn for each twin from its seed.

The cell's files say what a calibration found: the camera's intrinsics (camera_file), the camera's
mount on the flange (hand_eye_file), the gripping point (gripper.T_flange_tcp), where the pallet
stands (T_base_pallet). None of them is exact, and the twin's world is the truth they are off from:
it renders with the true intrinsics, mounts the camera and the fingers where they truly are and
stands each new pallet where the line put it. The cell never sees these errors, only their effect.
Sizes and their reasons: docs/simulator.md, "Commissioning errors". `ideal()` is the exact world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from simulators.scene.world import PALLET_INNER_MM
from vision.camera import CameraModel
from vision.geometry import Array, axis_angle_matrix, make_transform, rot_z

# One standard deviation (or half width, for the uniform pallet placement) of each error.
FOCAL_SD = 0.0015  # share of fx, fy: a chessboard calibration of 0.2-0.3 px RMS pins the focal length to ~0.1-0.2 %
PRINCIPAL_SD_PX = 1.5  # the principal point is the loosest of the intrinsics: 1-2 px
K1_SD = 0.003  # the radial term, at the residual of a 15-view calibration
HAND_EYE_SD_MM, HAND_EYE_SD_DEG = 0.4, 0.08  # a hand-eye calibration over 10-15 poses of a 0.05 mm repeatable arm
TCP_SD_MM, TCP_SD_DEG = 0.3, 0.1  # a gripping point taught by the four-point method, and the fingers' machining
PALLET_SHIFT_MM, PALLET_YAW_DEG = 3.0, 0.3  # a pallet stopped against the conveyor's guides and end stop


@dataclass(frozen=True)
class Commissioning:
    """What the twin's truth is off the cell's files by. `seed` also draws each new pallet's placement."""

    seed: int
    focal_scale: tuple[float, float] = (1.0, 1.0)
    principal_shift_px: tuple[float, float] = (0.0, 0.0)
    k1_shift: float = 0.0
    T_camera_error: Array = field(default_factory=lambda: np.eye(4))  # true mount = the file's @ this
    T_tcp_error: Array = field(default_factory=lambda: np.eye(4))  # true gripping point = the file's @ this
    pallet_placement: bool = False

    def camera(self, model: CameraModel) -> CameraModel:
        """The camera as it truly is, of which `model` is the calibration."""
        matrix = model.camera_matrix.copy()
        matrix[0, 0] *= self.focal_scale[0]
        matrix[1, 1] *= self.focal_scale[1]
        matrix[:2, 2] += self.principal_shift_px
        dist = model.dist_coeffs.copy()
        if dist.size:
            dist[0] += self.k1_shift
        return replace(model, camera_matrix=matrix, dist_coeffs=dist)

    def T_pallet_displacement(self, pallet: int) -> Array:
        """Where pallet number `pallet` (1, 2, ...) truly stands in the frame the cell's T_base_pallet names:
        shifted and turned about its middle."""
        if not self.pallet_placement:
            return np.eye(4)
        rng = np.random.default_rng([self.seed, 0x9A11E7, pallet])
        dx, dy = rng.uniform(-PALLET_SHIFT_MM, PALLET_SHIFT_MM, 2)
        yaw = math.radians(rng.uniform(-PALLET_YAW_DEG, PALLET_YAW_DEG))
        middle = np.array([PALLET_INNER_MM[0] / 2, PALLET_INNER_MM[1] / 2, 0.0])
        turn = make_transform(rot_z(yaw), middle - rot_z(yaw) @ middle)
        return make_transform(np.eye(3), [dx, dy, 0.0]) @ turn

    def summary(self) -> dict:
        """The errors in figures a person reads: for the truth and the benches' reports."""

        def rigid(T: Array) -> dict:
            angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(T[:3, :3]) - 1) / 2))))
            return {"mm": round(float(np.linalg.norm(T[:3, 3])), 3), "deg": round(angle, 4)}

        return {
            "focal_scale": [round(f, 5) for f in self.focal_scale],
            "principal_shift_px": [round(p, 2) for p in self.principal_shift_px],
            "k1_shift": round(self.k1_shift, 5),
            "hand_eye": rigid(self.T_camera_error),
            "tcp": rigid(self.T_tcp_error),
            "pallet_placement": self.pallet_placement,
        }


def ideal(seed: int = 0) -> Commissioning:
    """The exact world: the cell's files are the truth."""
    return Commissioning(seed)


def drawn(seed: int) -> Commissioning:
    """A commissioned cell's errors, drawn from the twin's seed (the same seed, the same cell)."""
    rng = np.random.default_rng([seed, 0xCA11B])

    def small_rigid(sd_mm: float, sd_deg: float) -> Array:
        rotation_vector = rng.normal(0.0, math.radians(sd_deg), 3)
        angle = float(np.linalg.norm(rotation_vector))
        rotation = axis_angle_matrix(rotation_vector / angle, angle) if angle > 0 else np.eye(3)
        return make_transform(rotation, rng.normal(0.0, sd_mm, 3))

    return Commissioning(
        seed,
        focal_scale=tuple(1.0 + rng.normal(0.0, FOCAL_SD, 2)),
        principal_shift_px=tuple(rng.normal(0.0, PRINCIPAL_SD_PX, 2)),
        k1_shift=float(rng.normal(0.0, K1_SD)),
        T_camera_error=small_rigid(HAND_EYE_SD_MM, HAND_EYE_SD_DEG),
        T_tcp_error=small_rigid(TCP_SD_MM, TCP_SD_DEG),
        pallet_placement=True,
    )
