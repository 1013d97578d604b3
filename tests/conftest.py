"""Shared fixtures: cameras, recipes and renderers of the digital twin."""

from __future__ import annotations

import os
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


# A worker gives way to the twin's modules once it runs anything else: the socket twin's UR simulator keeps
# a 2 ms cycle and an RTDE stream, which a starved process stalls for a second (the cell then holds, as
# it must when a real controller's stream stalls). Beside a busy core and the other worker's renders,
# bench cell's pallet held so (alarm 42 or 44) in suite runs 44-46, 48 and 49 (docs/testing.md).
OTHER_TESTS_NICENESS = 5
_GAVE_WAY: list[bool] = []


def pytest_runtest_setup(item: pytest.Item) -> None:
    group = item.get_closest_marker("xdist_group")
    if not _GAVE_WAY and group is not None and group.args[0] != TWIN_GROUP:
        os.nice(OTHER_TESTS_NICENESS)  # for the rest of this worker's life: niceness only rises
        _GAVE_WAY.append(True)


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
