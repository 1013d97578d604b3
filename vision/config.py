"""The one place where vision reads and writes its YAML: camera files and recipe files.

Every file is validated on load; an error names the file, the key and what was expected.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vision.camera import CameraModel
from vision.errors import ConfigError, RecipeError
from vision.recipes import DEFAULT_PAYLOAD_KG, MarkerSpec, PinLayout, PinSpec, Recipe, RecipeBook, WicketSize

_DIST_LENGTHS = (4, 5, 8, 12, 14)


def shipped(folder: str) -> Path:
    """A folder of the files shipped with the project: beside the packages in a source tree (or an
    editable install), else where a wheel installs them (pyproject.toml's data-files)."""
    source = Path(__file__).resolve().parents[1] / folder
    return source if source.is_dir() else Path(sys.prefix) / "share" / "wicket-cell" / folder


SHIPPED_RECIPES = shipped("recipes")
SHIPPED_CONFIG = shipped("config")
NEW_TYPES = shipped("new-types")  # wicket types none of the shipped recipes has: the twin's truth to teach from
WIDE_CAMERA = SHIPPED_CONFIG / "camera-8mm.yaml"  # quadrant shots from the first capture distance
CLOSE_CAMERA = SHIPPED_CONFIG / "camera-12mm.yaml"  # close-ups from the second capture distance


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CameraFile(_Strict):
    image_size: tuple[int, int] = Field(description="width, height in px")
    camera_matrix: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
    dist_coeffs: list[float] = Field(default_factory=lambda: [0.0] * 5)
    pixel_size_um: float | None = Field(default=None, gt=0)

    @field_validator("image_size")
    @classmethod
    def _positive_size(cls, value: tuple[int, int]) -> tuple[int, int]:
        if value[0] <= 0 or value[1] <= 0:
            raise ValueError("width and height must be positive")
        return value

    @field_validator("dist_coeffs")
    @classmethod
    def _dist_length(cls, value: list[float]) -> list[float]:
        if len(value) not in _DIST_LENGTHS:
            raise ValueError(f"OpenCV takes 4, 5, 8, 12 or 14 coefficients, got {len(value)}")
        return value

    @model_validator(mode="after")
    def _pinhole_matrix(self) -> CameraFile:
        k = np.asarray(self.camera_matrix)
        if k[0, 0] <= 0 or k[1, 1] <= 0:
            raise ValueError("camera_matrix: fx and fy must be positive")
        if k[1, 0] != 0 or k[2, 0] != 0 or k[2, 1] != 0 or k[2, 2] != 1:
            raise ValueError("camera_matrix: must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]")
        if k[0, 1] != 0:
            raise ValueError("camera_matrix: skew must be 0 (OpenCV's projection and undistortion ignore it)")
        width, height = self.image_size
        if not (0 <= k[0, 2] <= width and 0 <= k[1, 2] <= height):
            raise ValueError("camera_matrix: principal point (cx, cy) must lie inside the image")
        return self


class _MarkerModel(_Strict):
    dictionary: str
    id: int = Field(ge=0)
    size_mm: float = Field(gt=0)

    @field_validator("dictionary")
    @classmethod
    def _known_dictionary(cls, value: str) -> str:
        if not value.startswith("DICT_") or not hasattr(cv2.aruco, value):
            raise ValueError(f"not an OpenCV predefined dictionary: {value!r} (e.g. DICT_4X4_250, DICT_APRILTAG_36h11)")
        return value

    @model_validator(mode="after")
    def _id_in_dictionary(self) -> _MarkerModel:
        size = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary)).bytesList.shape[0]
        if self.id >= size:
            raise ValueError(f"id {self.id} is beyond {self.dictionary}, which holds ids 0..{size - 1}")
        return self


class _PinsModel(_Strict):
    a_mm: float = Field(gt=0)
    b_mm: float = 0.0
    search_region_mm: tuple[float, float] = (70.0, 70.0)
    height_mm: float = 10.0

    @field_validator("search_region_mm")
    @classmethod
    def _positive_region(cls, value: tuple[float, float]) -> tuple[float, float]:
        if value[0] <= 0 or value[1] <= 0:
            raise ValueError("width and height must be positive")
        return value


class _PinModel(_Strict):
    top_diameter_mm: float = Field(default=19.8, gt=0)
    grip_offset_mm: float = Field(default=25.0, gt=0)
    head_thickness_mm: float = Field(default=2.0, ge=0)
    shaft_diameter_mm: float = Field(default=6.0, gt=0)


class _WicketModel(_Strict):
    width_mm: float = Field(gt=0)
    length_mm: float = Field(gt=0)


class RecipeFile(_Strict):
    name: str = Field(min_length=1)
    number: int | None = Field(default=None, ge=1, le=65535)
    marker: _MarkerModel
    pins: _PinsModel
    pin: _PinModel = _PinModel()
    wicket: _WicketModel
    payload_kg: float = Field(default=DEFAULT_PAYLOAD_KG, gt=0)
    finger_spacing_mm: float | None = Field(default=None, gt=0)

    @model_validator(mode="after")
    def _pins_on_the_wicket(self) -> RecipeFile:
        if 2 * self.pins.a_mm >= self.wicket.width_mm:
            raise ValueError(f"pins.a_mm: 2 * a = {2 * self.pins.a_mm} must be less than wicket.width_mm")
        return self


def read_yaml(path: Path) -> Any:
    """A YAML file's top-level mapping; a ConfigError naming the file when it cannot be read or parsed."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot read the file ({exc.strerror or exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(str(path), "", f"not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise ConfigError(str(path), "", "expected a mapping of keys at the top level")
    return data


def validation_error(path: Path, exc: ValidationError, error_type: type[ConfigError] = ConfigError) -> ConfigError:
    """pydantic's first complaint as a ConfigError: the file, the dotted key, what was expected."""
    first = exc.errors()[0]
    key = ".".join(str(part) for part in first["loc"])
    message = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        message = "unknown key (a typo?)"
    elif first["type"] == "missing":
        message = "required key is missing"
    return error_type(str(path), key, message)


def camera_from_dict(data: dict[str, Any], source: str = "<camera>") -> CameraModel:
    try:
        parsed = CameraFile.model_validate(data)
    except ValidationError as exc:
        raise validation_error(Path(source), exc, ConfigError) from None
    return CameraModel(
        parsed.image_size, np.asarray(parsed.camera_matrix), np.asarray(parsed.dist_coeffs), parsed.pixel_size_um
    )


def load_camera(path: str | Path) -> CameraModel:
    path = Path(path)
    return camera_from_dict(read_yaml(path), str(path))


def camera_to_dict(camera: CameraModel) -> dict[str, Any]:
    data: dict[str, Any] = {
        "image_size": [int(camera.width), int(camera.height)],
        "camera_matrix": [[float(v) for v in row] for row in camera.camera_matrix],
        "dist_coeffs": [float(v) for v in camera.dist_coeffs],
    }
    if camera.pixel_size_um is not None:
        data["pixel_size_um"] = float(camera.pixel_size_um)
    return data


def save_camera(camera: CameraModel, path: str | Path) -> None:
    Path(path).write_text(
        yaml.safe_dump(camera_to_dict(camera), default_flow_style=None, sort_keys=False), encoding="utf-8"
    )


def recipe_from_dict(data: dict[str, Any], source: str = "<recipe>") -> Recipe:
    try:
        parsed = RecipeFile.model_validate(data)
    except ValidationError as exc:
        raise validation_error(Path(source), exc, RecipeError) from None
    return Recipe(
        name=parsed.name,
        number=parsed.number,
        marker=MarkerSpec(parsed.marker.dictionary, parsed.marker.id, parsed.marker.size_mm),
        pins=PinLayout(parsed.pins.a_mm, parsed.pins.b_mm, parsed.pins.search_region_mm, parsed.pins.height_mm),
        pin=PinSpec(
            parsed.pin.top_diameter_mm,
            parsed.pin.grip_offset_mm,
            parsed.pin.head_thickness_mm,
            parsed.pin.shaft_diameter_mm,
        ),
        wicket=WicketSize(parsed.wicket.width_mm, parsed.wicket.length_mm),
        payload_kg=parsed.payload_kg,
        finger_spacing_mm=parsed.finger_spacing_mm,
    )


def load_recipe(path: str | Path) -> Recipe:
    path = Path(path)
    return recipe_from_dict(read_yaml(path), str(path))


def recipe_to_dict(recipe: Recipe) -> dict[str, Any]:
    """A recipe as its YAML file holds it (the keys of docs/recipes.md)."""
    data: dict[str, Any] = {"name": recipe.name}
    if recipe.number is not None:
        data["number"] = recipe.number
    data["marker"] = {"dictionary": recipe.marker.dictionary, "id": recipe.marker.id, "size_mm": recipe.marker.size_mm}
    data["pins"] = {
        "a_mm": recipe.pins.a_mm,
        "b_mm": recipe.pins.b_mm,
        "search_region_mm": list(recipe.pins.search_region_mm),
        "height_mm": recipe.pins.height_mm,
    }
    data["pin"] = {
        "top_diameter_mm": recipe.pin.top_diameter_mm,
        "grip_offset_mm": recipe.pin.grip_offset_mm,
        "head_thickness_mm": recipe.pin.head_thickness_mm,
        "shaft_diameter_mm": recipe.pin.shaft_diameter_mm,
    }
    data["wicket"] = {"width_mm": recipe.wicket.width_mm, "length_mm": recipe.wicket.length_mm}
    data["payload_kg"] = recipe.payload_kg
    if recipe.finger_spacing_mm is not None:
        data["finger_spacing_mm"] = recipe.finger_spacing_mm
    return data


def save_recipe(recipe: Recipe, path: str | Path, comment: str) -> None:
    """Write a recipe file that loads back as this recipe (validated first: nothing invalid is written)."""
    data = recipe_to_dict(recipe)
    recipe_from_dict(data, str(path))
    lines = [f"# {line}" for line in comment.splitlines()]
    body = yaml.safe_dump({"name": data.pop("name"), **data}, sort_keys=False, default_flow_style=None)
    Path(path).write_text("\n".join(lines) + "\n" + body, encoding="utf-8")


def marker_spec(dictionary: str, marker_id: int, size_mm: float, source: str) -> MarkerSpec:
    """A marker as a recipe would hold it, validated as a recipe's `marker` key is."""
    try:
        parsed = _MarkerModel(dictionary=dictionary, id=marker_id, size_mm=size_mm)
    except ValidationError as exc:
        raise validation_error(Path(source), exc, RecipeError) from None
    return MarkerSpec(parsed.dictionary, parsed.id, parsed.size_mm)


def recipe_files(directory: str | Path) -> list[tuple[Path, Recipe]]:
    """Every `*.yaml` in a folder with its recipe; refuses two recipes with one marker, one name or one number."""
    directory = Path(directory)
    if not directory.is_dir():
        raise RecipeError(str(directory), "", "expected a folder of recipe YAML files")
    files = sorted(directory.glob("*.yaml"))
    if not files:
        raise RecipeError(str(directory), "", "no *.yaml recipe files in this folder")
    seen: dict[tuple[str, object], Path] = {}
    recipes = []
    for path in files:
        recipe = load_recipe(path)
        for key, value in (("marker", recipe.marker_key), ("name", recipe.name), ("number", recipe.number)):
            if value is None:
                continue
            if (key, value) in seen:
                raise RecipeError(str(path), key, f"{value} is already used by {seen[(key, value)]}")
            seen[(key, value)] = path
        recipes.append((path, recipe))
    return recipes


def load_recipes(directory: str | Path) -> RecipeBook:
    """Every `*.yaml` in a folder; refuses two recipes with one marker, one name or one number."""
    return RecipeBook(tuple(recipe for _, recipe in recipe_files(directory)))
