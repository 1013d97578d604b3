"""Shared fixtures: cameras, recipes and renderers of the digital twin."""

from __future__ import annotations

from pathlib import Path

import pytest

from simulators.scene.lenses import CLOSE_OPTICS, WIDE_OPTICS
from simulators.scene.render import Renderer
from tests.sims import TWIN_GROUP
from vision.camera import CameraModel
from vision.config import load_camera, load_recipes
from vision.recipes import RecipeBook

ROOT = Path(__file__).resolve().parents[1]


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """For `pytest -n 2 --dist loadgroup` (make test): the modules marked ON_THE_TWIN go to one worker, one
    after the other and first, since together they take longest; every other module goes whole to a
    worker (its simulators and module fixtures set up once). Two twins at a time would share two
    cores between two UR controllers, two renderers and two cells."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            module = getattr(item, "module", None)  # a test function's; other items have none
            item.add_marker(pytest.mark.xdist_group(module.__name__ if module else item.nodeid))
    items.sort(
        key=lambda item: item.get_closest_marker("xdist_group").args[0] != TWIN_GROUP
    )  # stable: files keep their order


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
    return Renderer(close_camera, CLOSE_OPTICS)


@pytest.fixture(scope="session")
def wide_renderer(wide_camera: CameraModel) -> Renderer:
    return Renderer(wide_camera, WIDE_OPTICS)
