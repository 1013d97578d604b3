"""Shared fixtures: cameras, recipes and renderers of the digital twin."""

from __future__ import annotations

from pathlib import Path

import pytest

from vision.camera import CameraModel
from vision.config import load_camera, load_recipes
from vision.recipes import RecipeBook
from simulators.scene.render import Optics, Renderer

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def book() -> RecipeBook:
    return load_recipes(ROOT / "recipes")


@pytest.fixture(scope="session")
def close_camera() -> CameraModel:
    return load_camera(ROOT / "config" / "camera-12mm.yaml")


@pytest.fixture(scope="session")
def wide_camera() -> CameraModel:
    return load_camera(ROOT / "config" / "camera-8mm.yaml")


@pytest.fixture(scope="session")
def close_renderer(close_camera: CameraModel) -> Renderer:
    return Renderer(close_camera, Optics(f_number=11.0, focus_distance_mm=300.0))


@pytest.fixture(scope="session")
def wide_renderer(wide_camera: CameraModel) -> Renderer:
    return Renderer(wide_camera, Optics(f_number=11.0, focus_distance_mm=250.0))
