"""Checks on incoming images: what the vision refuses to analyse, with a clear reason."""

from __future__ import annotations

import numpy as np

from vision.camera import CameraModel
from vision.errors import VisionError


def check_image(image: np.ndarray | None, camera: CameraModel, source: str = "image") -> np.ndarray:
    """The image as a 2-D uint8 array of the camera's size, or a VisionError saying what is wrong."""
    if image is None or not isinstance(image, np.ndarray) or image.size == 0:
        raise VisionError(f"{source}: empty or unreadable image")
    if image.ndim == 3 and image.shape[2] in (3, 4):
        image = image[..., :3].mean(axis=2).astype(np.uint8)
    if image.ndim != 2:
        raise VisionError(f"{source}: expected a Mono8 image, got an array of shape {image.shape}")
    if image.dtype != np.uint8:
        raise VisionError(f"{source}: expected 8-bit pixels, got {image.dtype}")
    if (image.shape[1], image.shape[0]) != tuple(camera.image_size):
        raise VisionError(
            f"{source}: image is {image.shape[1]} x {image.shape[0]} px but the camera model is "
            f"{camera.width} x {camera.height} px (wrong camera file?)"
        )
    low, high = np.percentile(image[::8, ::8], [1, 99])
    if high < 12:
        raise VisionError(f"{source}: image is black (99th percentile {high:.0f}): light off or lens capped?")
    if low > 243:
        raise VisionError(f"{source}: image is saturated (1st percentile {low:.0f}): exposure far too long?")
    if high - low < 8:
        raise VisionError(f"{source}: image has no contrast (grey levels {low:.0f}..{high:.0f})")
    return image
