"""Option types the command lines share: each refuses a malformed value by saying what it expected."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import cv2
import numpy as np

from vision.errors import VisionError


def numbers(text: str, count: int | None = None, what: str = "comma-separated numbers") -> list[float]:
    """Comma-separated numbers: at least one, or exactly `count`."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or (count is not None and len(values) != count):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return values


def point_mm(text: str) -> np.ndarray:
    return np.array(numbers(text, 3, "X,Y,Z in mm"))


def int_pair(text: str, what: str) -> tuple[int, int]:
    """AxB in whole numbers (an image's WIDTHxHEIGHT, a board's COLSxROWS)."""
    match = re.fullmatch(r"(\d+)x(\d+)", text)
    if match is None:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return int(match.group(1)), int(match.group(2))


def read_image(path: str | Path, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    """An image file as OpenCV reads it; a missing or unreadable file is said so, with its path."""
    if not Path(path).is_file():
        raise VisionError(f"{path}: no such image file")
    image = cv2.imread(str(path), flags)
    if image is None:
        raise VisionError(f"{path}: not an image OpenCV can read")
    return image
