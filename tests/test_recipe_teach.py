"""`wicket-cell recipe teach` and `recipe check` on rendered wickets of types none of the shipped recipes has."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from cell.cli import EX_CONFIG, main
from simulators.harness.run import twin_config_with
from simulators.scene.lenses import FIRST_DISTANCE_MM
from simulators.scene.render import Renderer
from simulators.scene.views import teach_views, view_over
from simulators.scene.world import Disturbance, Pallet, make_pin, still_pallet
from vision.camera import CameraModel
from vision.config import NEW_TYPES, SHIPPED_CONFIG, SHIPPED_RECIPES, WIDE_CAMERA, load_recipe, save_recipe
from vision.geometry import apply_transform
from vision.recipes import PinSpec, Recipe

CHECK_OFFSET_MM = (-40.0, -30.0, 20.0)


NARROW = load_recipe(NEW_TYPES / "t-narrow.yaml")
WIDE = load_recipe(NEW_TYPES / "t-wide.yaml")


@dataclass(frozen=True)
class Images:
    folder: Path
    teach: dict[str, list[str]]  # by recipe name: three views of a still wicket
    check: dict[str, str]  # by recipe name: the wicket as transport leaves it, from elsewhere
    no_marker: str
    marker_twice: str
    pin_missing: str
    two_pins: str  # a second pin on the +a side
    wide_top: str  # the narrow type with 25 mm pin tops
    moved_pin: str  # the narrow type's marker, its +a pin 10 mm farther out


def _write(
    folder: Path, name: str, renderer: Renderer, pallet: Pallet, view: np.ndarray | None = None, extra_pins=()
) -> str:
    """One render (by default straight over the markers' middle from the first distance) as a PNG."""
    centre = np.mean([w.marker_center for w in pallet.wickets], axis=0)
    view = view_over(centre, FIRST_DISTANCE_MM) if view is None else view
    result = renderer.render(pallet, view, seed=len(name), extra_pins=extra_pins)
    path = folder / f"{name}.png"
    cv2.imwrite(str(path), result.image)
    return str(path)


@pytest.fixture(scope="module")
def images(tmp_path_factory, wide_renderer: Renderer, wide_camera: CameraModel) -> Images:
    """Twelve renders (and two images painted over), shared by the module's tests. The narrow type's views
    come from `sim render --shots teach`, as docs/recipes.md takes them on the twin (its seed, 17, turns
    the wicket by 17 deg); the wide type's from the same scene and views rendered here."""
    folder = tmp_path_factory.mktemp("teach")
    truth = folder / "truth"
    truth.mkdir()
    save_recipe(NARROW, truth / "t-narrow.yaml", "The twin's truth of the narrow type.")
    rendered = folder / "narrow"
    assert (
        main(["sim", "render", "--seed", "17", "--shots", "teach", "--recipes", str(truth), "-o", str(rendered)]) == 0
    )
    teach = {NARROW.name: sorted(str(path) for path in rendered.glob("teach-*.png"))}
    assert len(teach[NARROW.name]) == len(teach_views(np.zeros(3), FIRST_DISTANCE_MM))
    still = still_pallet(WIDE, -160.0, seed=7)
    views = teach_views(still.wickets[0].marker_center, FIRST_DISTANCE_MM)
    teach[WIDE.name] = [_write(folder, f"{WIDE.name}-{i}", wide_renderer, still, view) for i, view in enumerate(views)]
    check: dict[str, str] = {}
    for recipe, yaw in ((NARROW, 17.0), (WIDE, -160.0)):
        moved = still_pallet(recipe, yaw + 35.0, seed=8, disturbance=Disturbance())
        check_view = view_over(moved.wickets[0].marker_center, FIRST_DISTANCE_MM, CHECK_OFFSET_MM)
        check[recipe.name] = _write(folder, f"{recipe.name}-check", wide_renderer, moved, check_view)
    narrow = still_pallet(NARROW, 17.0, seed=7).wickets[0]
    neighbour = replace(still_pallet(NARROW, 12.0, seed=7, centre_x_mm=830.0).wickets[0], index=1)
    marker_twice = _write(folder, "marker-twice", wide_renderer, Pallet((narrow, neighbour), 80.0, 7))
    # A second pin on the +a side, 40 mm nearer the marker, at the pins' height: which is the wicket's?
    second = apply_transform(narrow.T_pallet_marker, np.array([45.0, -12.0, 14.0]))
    extra = (make_pin(NARROW, second, narrow.T_pallet_marker[:3, 2]),)
    two_pins = _write(folder, "two-pins", wide_renderer, Pallet((narrow,), 80.0, 7), extra_pins=extra)
    big_heads = replace(NARROW, pin=PinSpec(top_diameter_mm=25.0))
    wide_top = _write(folder, "wide-top", wide_renderer, still_pallet(big_heads, 17.0, seed=7))
    farther = replace(NARROW, pins=replace(NARROW.pins, a_mm=NARROW.pins.a_mm + 10.0))
    moved_pin = _write(folder, "moved-pin", wide_renderer, still_pallet(farther, 17.0, seed=7))
    # The first view with the marker, or the +a pin's head, painted over in the bag's grey.
    first_view = np.linalg.inv(teach_views(narrow.marker_center, FIRST_DISTANCE_MM)[0])
    painted = []
    for name, point, half_px in (
        ("no-marker", narrow.marker_center, 75),
        ("pin-missing", narrow.pins[0].top_center, 40),
    ):
        picture = cv2.imread(teach[NARROW.name][0], cv2.IMREAD_GRAYSCALE)
        u, v = (int(c) for c in wide_camera.project((first_view @ np.append(point, 1.0))[:3])[0])
        bag = int(np.median(picture[v - 2 * half_px : v + 2 * half_px, u - 2 * half_px : u + 2 * half_px]))
        picture[v - half_px : v + half_px, u - half_px : u + half_px] = bag
        painted.append(str(folder / f"{name}.png"))
        cv2.imwrite(painted[-1], picture)
    no_marker, pin_missing = painted
    return Images(folder, teach, check, no_marker, marker_twice, pin_missing, two_pins, wide_top, moved_pin)


def _teach(recipe: Recipe, image_paths: list[str], output: Path, *extra: str) -> list[str]:
    marker = f"{recipe.marker.dictionary}:{recipe.marker.id}:{recipe.marker.size_mm:g}"
    return [
        "recipe",
        "teach",
        *image_paths,
        "--camera",
        str(WIDE_CAMERA),
        "--marker",
        marker,
        "--name",
        recipe.name,
        "--number",
        str(recipe.number),
        "--width-mm",
        f"{recipe.wicket.width_mm:g}",
        "--length-mm",
        f"{recipe.wicket.length_mm:g}",
        "-o",
        str(output),
        *extra,
    ]


@pytest.fixture(scope="module")
def taught(images: Images) -> dict[str, Path]:
    """Each new type taught from its three views (the recipes are written beside the images)."""
    paths = {}
    for recipe in (NARROW, WIDE):
        output = images.folder / f"{recipe.name}.yaml"
        assert main(_teach(recipe, images.teach[recipe.name], output, "--annotate", str(images.folder))) == 0
        paths[recipe.name] = output
    return paths


@pytest.mark.parametrize("truth", [NARROW, WIDE], ids=lambda r: r.name)
def test_taught_pins_match_the_truth(taught: dict[str, Path], truth: Recipe) -> None:
    recipe = load_recipe(taught[truth.name])
    assert abs(recipe.pins.a_mm - truth.pins.a_mm) <= 1.5
    assert abs(recipe.pins.b_mm - truth.pins.b_mm) <= 1.5
    assert abs(recipe.pins.height_mm - truth.pins.height_mm) <= 3.0
    assert recipe.marker == truth.marker and recipe.number == truth.number
    assert recipe.finger_spacing_mm is not None and abs(recipe.finger_spacing_mm - recipe.pin_spacing_mm) < 3.0
    assert recipe.pins.search_region_mm == (70.0, 70.0)  # the shipped size: three views agree well


def test_json_prints_the_values_with_their_spreads(images: Images, tmp_path: Path, capsys) -> None:
    assert main(_teach(NARROW, images.teach[NARROW.name], tmp_path / "r.yaml", "--json")) == 0
    report = json.loads(capsys.readouterr().out)
    a = report["values"]["a_mm"]
    assert len(a["per_image"]) == 3 and a["spread"] is not None and a["spread"] < 1.5
    assert abs(a["mean"] - NARROW.pins.a_mm) <= 1.5
    assert report["search_region_mm"] == [70.0, 70.0]
    diameters = report["top_diameters_mm"]
    assert set(diameters) == set(images.teach[NARROW.name])
    assert all(abs(d - 19.8) < 1.0 for pair in diameters.values() for d in pair)


def test_each_view_is_annotated(images: Images, taught: dict[str, Path]) -> None:
    for path in images.teach[WIDE.name]:
        picture = cv2.imread(str(images.folder / (Path(path).stem + "-taught.png")))
        assert picture is not None and picture.ndim == 3
        assert np.any(picture[..., 0] != picture[..., 2])  # drawn in colour over the grey view


def test_taught_recipes_pass_config_check_in_the_twins_recipes(taught: dict[str, Path], tmp_path: Path, capsys) -> None:
    shutil.copytree(SHIPPED_CONFIG, tmp_path / "config")
    shutil.copytree(SHIPPED_RECIPES, tmp_path / "recipes")
    for path in taught.values():
        shutil.copy(path, tmp_path / "recipes")
    assert main(["config", "check", str(tmp_path / "config" / "cell-twin.yaml"), "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)["recipes"]
    assert {"t-narrow", "t-wide", "s4-medium"} <= set(listed)


def test_recipe_check_finds_the_wicket_in_further_images(images: Images, taught: dict[str, Path], capsys) -> None:
    for recipe in (NARROW, WIDE):
        assert (
            main(["recipe", "check", str(taught[recipe.name]), images.check[recipe.name], "--camera", str(WIDE_CAMERA)])
            == 0
        )
        out = capsys.readouterr().out
        assert f"found {recipe.name} (marker {recipe.marker.id})" in out and "+a (" in out


def test_recipe_check_says_why_a_wicket_is_not_found(images: Images, taught: dict[str, Path], capsys) -> None:
    paths = [images.no_marker, images.pin_missing]
    assert main(["recipe", "check", str(taught[NARROW.name]), *paths, "--camera", str(WIDE_CAMERA)]) == 2
    out = capsys.readouterr().out
    assert f"{images.no_marker}: not found: no marker" in out
    assert f"{images.pin_missing}: not found: marker 101: no pin found in the +a region" in out


def _refused(argv: list[str], capsys) -> str:
    assert main(argv) == 2
    return capsys.readouterr().err


def test_an_image_without_the_marker_is_refused(images: Images, tmp_path: Path, capsys) -> None:
    err = _refused(_teach(NARROW, [images.teach[NARROW.name][1], images.no_marker], tmp_path / "r.yaml"), capsys)
    assert f"{images.no_marker}: marker DICT_4X4_250 id 101 not found" in err
    assert not (tmp_path / "r.yaml").exists()


def test_a_marker_found_twice_is_refused(images: Images, tmp_path: Path, capsys) -> None:
    err = _refused(_teach(NARROW, [images.marker_twice], tmp_path / "r.yaml"), capsys)
    assert f"{images.marker_twice}: marker DICT_4X4_250 id 101 found 2 times" in err


def test_a_missing_pin_is_refused(images: Images, tmp_path: Path, capsys) -> None:
    err = _refused(_teach(NARROW, [images.pin_missing], tmp_path / "r.yaml"), capsys)
    assert f"{images.pin_missing}: no pin found on the +a side of marker 101" in err


def test_two_pins_on_one_side_are_refused_as_ambiguous(images: Images, tmp_path: Path, capsys) -> None:
    err = _refused(_teach(NARROW, [images.two_pins], tmp_path / "r.yaml"), capsys)
    assert f"{images.two_pins}: ambiguous: 2 pins on the +a side of marker 101" in err


def test_a_pin_top_of_another_diameter_is_refused(images: Images, tmp_path: Path, capsys) -> None:
    err = _refused(_teach(NARROW, [images.wide_top], tmp_path / "r.yaml"), capsys)
    assert f"{images.wide_top}: the +a pin's top measures" in err and "not the recipe's 19.8 mm" in err


def test_images_that_disagree_are_refused(images: Images, tmp_path: Path, capsys) -> None:
    err = _refused(_teach(NARROW, [*images.teach[NARROW.name][:2], images.moved_pin], tmp_path / "r.yaml"), capsys)
    assert "the images disagree on a:" in err and images.moved_pin in err


@pytest.mark.parametrize("key", ["marker", "number"])
def test_a_marker_or_number_another_recipe_uses_is_refused(images: Images, tmp_path: Path, capsys, key: str) -> None:
    """A clash would make the cell feed one type as another: refused as a configuration error, naming the other file."""
    clash = replace(NARROW, marker=replace(NARROW.marker, id=4)) if key == "marker" else replace(NARROW, number=4)
    argv = _teach(clash, images.teach[NARROW.name], tmp_path / "r.yaml", "--recipes", str(SHIPPED_RECIPES))
    assert main(argv) == EX_CONFIG
    err = capsys.readouterr().err
    assert f"r.yaml: {key}:" in err and "s4-medium.yaml" in err
    assert not (tmp_path / "r.yaml").exists()


def test_teaching_by_the_robot_needs_a_teach_place_in_cell_yaml(tmp_path: Path, capsys) -> None:
    """Refused before anything connects or moves (no robot answers here: a later refusal would say so)."""
    written = twin_config_with(tmp_path / "cell.yaml", {})
    data = yaml.safe_load(written.read_text())
    del data["teach"]
    written.write_text(yaml.safe_dump(data))
    argv = _teach(WIDE, [], tmp_path / "r.yaml")
    argv[argv.index("--camera") : argv.index("--camera") + 2] = ["--config", str(written)]
    assert main(argv) == EX_CONFIG
    assert f"{written}: teach: a teach section: look_at_mm" in capsys.readouterr().err
    assert not (tmp_path / "r.yaml").exists()


@pytest.mark.parametrize(
    ("extra", "said"),
    [
        (["--config", str(SHIPPED_CONFIG / "cell-twin.yaml")], "give overview IMAGEs (with --camera) or --config"),
        (["--views", "2"], "--views: at least 3, got 2"),
        (["--save", "views"], "--views and --save are for the robot's views: give them with --config"),
    ],
    ids=["images-and-config", "two-views", "save-without-config"],
)
def test_teach_options_that_do_not_fit_are_refused(images: Images, tmp_path: Path, capsys, extra, said) -> None:
    argv = _teach(NARROW, images.teach[NARROW.name], tmp_path / "r.yaml", *extra)
    if extra[0] == "--views":  # views are the robot's: asked of a teach by the robot
        argv = [a for a in argv if a not in images.teach[NARROW.name]]
        argv[argv.index("--camera") : argv.index("--camera") + 2] = ["--config", str(SHIPPED_CONFIG / "cell-twin.yaml")]
    with pytest.raises(SystemExit) as exited:
        main(argv)
    assert exited.value.code == 2 and said in capsys.readouterr().err


def test_the_first_recipe_of_an_empty_folder_is_taught(images: Images, tmp_path: Path) -> None:
    (tmp_path / "recipes").mkdir()
    output = tmp_path / "recipes" / "t-narrow.yaml"
    argv = _teach(NARROW, images.teach[NARROW.name], output, "--recipes", str(tmp_path / "recipes"))
    assert main(argv) == 0 and load_recipe(output).name == NARROW.name
