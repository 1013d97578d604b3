"""cell.yaml: the shipped twin example loads, and every kind of mistake is refused naming file and key."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml

from cell.config import load_cell
from simulators.cell.world import CellLayout
from vision.errors import ConfigError, RecipeError

ROOT = Path(__file__).resolve().parents[1]
TWIN = ROOT / "config" / "cell-twin.yaml"


def test_the_twin_example_loads_and_agrees_with_the_twin() -> None:
    config = load_cell(TWIN)
    layout = CellLayout()
    assert np.allclose(config.T_base_pallet, layout.T_base_pallet)
    assert np.allclose(config.T_tool_camera, layout.T_flange_camera)
    assert np.allclose(np.asarray(config.file.gripper.T_flange_tcp), layout.T_flange_tcp)
    assert config.camera.image_size == (1600, 1200) and config.recipes.recipes
    assert config.file.devices.plc.poll_hz >= 10.0


def broken(tmp_path: Path, change: Callable[[dict], object]) -> Path:
    """A copy of the twin example beside copies of its files, with one change."""
    data = yaml.safe_load(TWIN.read_text())
    change(data)
    for name in ("camera-8mm.yaml", "hand-eye-twin.yaml"):
        (tmp_path / name).write_text((ROOT / "config" / name).read_text())
    data["recipes"] = str(ROOT / "recipes")
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    "change, key, expected",
    [
        (lambda d: d["devices"]["plc"].update(poll_hz=5), "devices.plc.poll_hz", "greater than or equal to 10"),
        (lambda d: d["devices"]["robot"].update(model="ur20"), "devices.robot.model", "ur10e"),
        (lambda d: d.update(speeds={"linear_mm_s": -1}), "speeds.linear_mm_s", "greater than 0"),
        (
            lambda d: d.update(T_base_pallet=[[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),
            "T_base_pallet",
            "rotation",
        ),
        (lambda d: d.update(tolerance=3), "tolerance", "unknown key"),
        (lambda d: d.pop("gripper"), "gripper", "required key is missing"),
        (lambda d: d["policies"].update(pin_not_found="pray"), "policies.pin_not_found", "reshoot_then_skip"),
        (lambda d: d["capture"].update(close_up_tilt_deg=60), "capture.close_up_tilt_deg", "less than or equal to 45"),
        (lambda d: d["pallet"].update(layer_height_mm=0), "pallet.layer_height_mm", "greater than 0"),
        (lambda d: d["gripper"].update(axis_margin_deg=10), "gripper", "smaller than their tolerances"),
        (  # a shot 51 x 38 mm: no number of shots overlaps by a marker's diagonal and the margin
            lambda d: d["capture"].update(first_distance_mm=60),
            "capture.first_distance_mm",
            "no number of shots covers pallet.inner_mm without a gap",
        ),
    ],
)
def test_a_mistake_names_the_file_the_key_and_what_was_expected(tmp_path, change, key, expected) -> None:
    path = broken(tmp_path, change)
    with pytest.raises(ConfigError) as error:
        load_cell(path)
    assert error.value.path == str(path) and error.value.key == key
    assert expected in str(error.value)


def test_a_malformed_recipe_refuses_the_cell_naming_the_recipe_file_and_key(tmp_path) -> None:
    recipes = tmp_path / "recipes"
    recipes.mkdir()
    for recipe in (ROOT / "recipes").glob("*.yaml"):
        (recipes / recipe.name).write_text(recipe.read_text())
    bad = recipes / "s3-compact.yaml"
    bad.write_text(bad.read_text().replace("a_mm: ", "a_mm: wide #"))
    path = broken(tmp_path, lambda d: None)
    data = yaml.safe_load(path.read_text())
    data["recipes"] = str(recipes)
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(RecipeError) as error:
        load_cell(path)
    assert error.value.path == str(bad) and error.value.key == "pins.a_mm"


def test_a_missing_calibration_file_is_named(tmp_path) -> None:
    path = broken(tmp_path, lambda d: d.update(hand_eye_file="nowhere.yaml"))
    with pytest.raises(ConfigError, match="hand_eye_file.*'nowhere.yaml' does not exist"):
        load_cell(path)


def test_a_bad_hand_eye_file_is_named_with_its_key(tmp_path) -> None:
    path = broken(tmp_path, lambda d: None)
    (tmp_path / "hand-eye-twin.yaml").write_text("T_tool_camera: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n")
    with pytest.raises(ConfigError) as error:
        load_cell(path)
    assert error.value.path.endswith("hand-eye-twin.yaml") and error.value.key.startswith("T_tool_camera")


def config_check(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cell.cli", "config", "check", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_config_check_reports_a_valid_file_and_one_line_for_a_bad_one(tmp_path) -> None:
    ok = config_check(str(TWIN), "--json")
    assert ok.returncode == 0, ok.stderr
    summary = json.loads(ok.stdout)
    assert summary["robot"] == "ur10e at 127.0.0.1"
    overview = summary["overview"]  # the twin's 8 mm lens from 650 mm: 3 x 2 shots of 556 x 415 mm
    assert overview["shots"] == 6 and overview["grid"] == [3, 2] and overview["footprint_mm"] == [555.9, 414.8]
    assert overview["least_overlap_mm"] >= overview["needed_overlap_mm"] == 52.4
    text = config_check(str(TWIN))
    assert text.returncode == 0 and "  overview: {'shots': 6, 'grid': [3, 2]" in text.stdout
    bad = broken(tmp_path, lambda d: d["devices"]["plc"].update(port=70000))
    result = config_check(str(bad))
    assert result.returncode == 78  # EX_CONFIG: the unit file's RestartPreventExitStatus
    assert result.stderr.strip().splitlines()[-1].startswith(f"wicket-cell config check: {bad}: devices.plc.port:")


def test_config_check_refuses_a_first_capture_distance_no_overview_covers(tmp_path) -> None:
    blind = broken(tmp_path, lambda d: d["capture"].update(first_distance_mm=60))  # a shot sees 51 x 38 mm
    result = config_check(str(blind))
    assert result.returncode == 78
    refusal = result.stderr.strip().splitlines()[-1]
    assert refusal.startswith(f"wicket-cell config check: {blind}: capture.first_distance_mm: from 60 mm")
    assert "camera-8mm.yaml" in refusal and "pallet.inner_mm" in refusal
