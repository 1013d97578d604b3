"""Camera and recipe files: round trips, the shipped recipes, and clear errors for bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from vision.config import load_camera, load_recipe, load_recipes, save_camera
from vision.errors import ConfigError, RecipeError

ROOT = Path(__file__).resolve().parents[1]
GOOD_CAMERA = {
    "image_size": [1600, 1200],
    "camera_matrix": [[2833.0, 0.0, 800.0], [0.0, 2833.0, 600.0], [0.0, 0.0, 1.0]],
    "dist_coeffs": [-0.06, 0.08, 0.0, 0.0, 0.0],
    "pixel_size_um": 4.4,
}


def write(path: Path, data: object) -> Path:
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def test_camera_round_trip(tmp_path: Path) -> None:
    camera = load_camera(write(tmp_path / "c.yaml", GOOD_CAMERA))
    save_camera(camera, tmp_path / "d.yaml")
    again = load_camera(tmp_path / "d.yaml")
    assert again.image_size == (1600, 1200)
    np.testing.assert_array_equal(again.camera_matrix, camera.camera_matrix)
    np.testing.assert_array_equal(again.dist_coeffs, [-0.06, 0.08, 0.0, 0.0, 0.0])
    assert again.pixel_size_um == 4.4
    assert camera.image_distance_mm == pytest.approx(12.4652)


@pytest.mark.parametrize(
    ("change", "key", "words"),
    [
        (
            {"camera_matrix": [[2833.0, 0.0, 800.0], [0.0, 2833.0, 600.0], [0.0, 1.0, 1.0]]},
            "camera_matrix",
            "[[fx, 0, cx]",
        ),
        ({"camera_matrix": [[-5.0, 0.0, 800.0], [0.0, 2833.0, 600.0], [0.0, 0.0, 1.0]]}, "camera_matrix", "positive"),
        (
            {"camera_matrix": [[2833.0, 0.0, 5000.0], [0.0, 2833.0, 600.0], [0.0, 0.0, 1.0]]},
            "camera_matrix",
            "inside the image",
        ),
        (
            {"camera_matrix": [[2833.0, 5.0, 800.0], [0.0, 2833.0, 600.0], [0.0, 0.0, 1.0]]},
            "camera_matrix",
            "skew must be 0",
        ),
        ({"dist_coeffs": [0.1, 0.2, 0.3]}, "dist_coeffs", "4, 5, 8, 12 or 14"),
        ({"image_size": [0, 1200]}, "image_size", "positive"),
        ({"focal": 3}, "focal", "unknown key"),
    ],
)
def test_bad_camera_names_file_and_key(tmp_path: Path, change: dict, key: str, words: str) -> None:
    path = write(tmp_path / "cam.yaml", {**GOOD_CAMERA, **change})
    with pytest.raises(ConfigError) as info:
        load_camera(path)
    message = str(info.value)
    assert str(path) in message and key in message and words in message


def test_missing_camera_matrix(tmp_path: Path) -> None:
    data = dict(GOOD_CAMERA)
    del data["camera_matrix"]
    with pytest.raises(ConfigError, match="camera_matrix: required key is missing"):
        load_camera(write(tmp_path / "cam.yaml", data))


def test_corrupted_yaml_gives_line(tmp_path: Path) -> None:
    path = tmp_path / "cam.yaml"
    path.write_text("image_size: [1600, 1200\ncamera_matrix: {", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"not valid YAML at line \d+"):
        load_camera(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_camera(tmp_path / "nope.yaml")


def test_shipped_recipes() -> None:
    book = load_recipes(ROOT / "recipes")
    widths = sorted(r.wicket.width_mm for r in book.recipes)
    assert len(book.recipes) >= 6 and widths[0] <= 190 and widths[-1] >= 750
    for recipe in book.recipes:
        assert recipe.marker.dictionary == "DICT_4X4_250"
        assert book.by_marker("DICT_4X4_250", recipe.marker.id) is recipe
        assert book.by_number(recipe.number) is recipe
    medium = book.by_name("s4-medium")
    assert medium is not None and medium.pins.a_mm == 140.0 and medium.pin.grip_offset_mm == 25.0


RECIPE = {
    "name": "s4-medium",
    "number": 4,
    "marker": {"dictionary": "DICT_4X4_50", "id": 4, "size_mm": 30.0},
    "pins": {"a_mm": 140.0, "b_mm": 0.0, "search_region_mm": [70.0, 70.0], "height_mm": 10.0},
    "pin": {"top_diameter_mm": 19.8, "grip_offset_mm": 25.0, "head_thickness_mm": 2.0},
    "wicket": {"width_mm": 380.0, "length_mm": 260.0},
}


def test_recipe_defaults(tmp_path: Path) -> None:
    data = {k: v for k, v in RECIPE.items() if k != "pin"}
    data["pins"] = {"a_mm": 100.0}
    recipe = load_recipe(write(tmp_path / "r.yaml", data))
    assert recipe.pin.top_diameter_mm == 19.8 and recipe.pins.search_region_mm == (70.0, 70.0)
    assert recipe.pins.height_mm == 10.0 and recipe.finger_spacing_mm is None


@pytest.mark.parametrize(
    ("change", "key", "words"),
    [
        (
            {"marker": {"dictionary": "DICT_9X9_1", "id": 4, "size_mm": 30.0}},
            "marker.dictionary",
            "not an OpenCV predefined dictionary",
        ),
        ({"marker": {"dictionary": "DICT_4X4_50", "id": 50, "size_mm": 30.0}}, "marker", "ids 0..49"),
        ({"marker": {"dictionary": "DICT_4X4_50", "id": 4, "size_mm": -1}}, "marker.size_mm", "greater than 0"),
        ({"pins": {"a_mm": 200.0}}, "pins.a_mm", "less than wicket.width_mm"),
        ({"pins": {"a_mm": "wide"}}, "pins.a_mm", "valid number"),
        ({"wicket": {"width_mm": 380.0}}, "wicket.length_mm", "required key is missing"),
    ],
)
def test_bad_recipe_names_file_and_key(tmp_path: Path, change: dict, key: str, words: str) -> None:
    path = write(tmp_path / "bad.yaml", {**RECIPE, **change})
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    message = str(info.value)
    assert str(path) in message and key in message and words in message, message


def test_two_recipes_with_one_marker_are_refused(tmp_path: Path) -> None:
    write(tmp_path / "a.yaml", RECIPE)
    write(tmp_path / "b.yaml", {**RECIPE, "name": "other", "number": 5})
    with pytest.raises(RecipeError, match=r"b.yaml: marker: \('DICT_4X4_50', 4\) is already used by .*a.yaml"):
        load_recipes(tmp_path)


def test_empty_recipe_folder(tmp_path: Path) -> None:
    with pytest.raises(RecipeError, match="no \\*.yaml"):
        load_recipes(tmp_path)
