"""The command line: JSON contracts, reproducible renders, one clear line on bad input, import rules at run time."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cell.cli", *args], capture_output=True, text=True, cwd=ROOT, timeout=300
    )


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("render")
    result = run("sim", "render", "--seed", "12", "--layers", "1", "--shots", "closeups", "-o", str(out))
    assert result.returncode == 0, result.stderr
    return out


def test_render_writes_images_truth_and_camera(rendered: Path) -> None:
    images = sorted(rendered.glob("closeup-*.png"))
    assert images and (rendered / "camera.yaml").is_file()
    truth = json.loads(images[0].with_suffix(".json").read_text())
    assert truth["seed"] == 12 and truth["wickets"]


def test_render_is_reproducible(rendered: Path, tmp_path: Path) -> None:
    result = run("sim", "render", "--seed", "12", "--layers", "1", "--shots", "closeups", "-o", str(tmp_path))
    assert result.returncode == 0
    assert (tmp_path / "closeup-00.png").read_bytes() == (rendered / "closeup-00.png").read_bytes()


def test_measure_pin_json_matches_truth(rendered: Path) -> None:
    result = run(
        "vision", "measure-pin", str(rendered / "closeup-00.png"), "--camera", str(rendered / "camera.yaml"), "--json"
    )
    assert result.returncode == 0, result.stderr
    pins = json.loads(result.stdout)["pins"]
    first = pins[0]
    assert set(first) >= {"top_center_mm", "axis", "theta_deg", "grip_point_mm", "ellipse_px"}
    assert set(first["ellipse_px"]) == {"center", "axes", "angle_deg"}
    truth = json.loads((rendered / "closeup-00.json").read_text())
    centred = min(
        (p for w in truth["wickets"] for p in w["pins"]),
        key=lambda p: abs(p["pixel"][0] - 800) + abs(p["pixel"][1] - 600),
    )
    assert all(abs(a - b) < 0.5 for a, b in zip(first["top_center_mm"], centred["top_center_mm"], strict=True))
    assert abs(sum(a * a for a in first["axis"]) - 1.0) < 1e-5


def test_find_wickets_and_annotate(tmp_path: Path) -> None:
    assert run("sim", "render", "--seed", "3", "--layers", "1", "-o", str(tmp_path)).returncode == 0
    image, camera = str(tmp_path / "quadrant-00.png"), str(tmp_path / "camera.yaml")
    result = run("vision", "find-wickets", image, "--camera", camera, "--recipes", str(ROOT / "recipes"), "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert set(data) == {"wickets", "incomplete"}
    for wicket in data["wickets"]:
        assert len(wicket["pins"]) == 2 and {"recipe", "marker_id", "marker_center_mm", "marker_yaw_deg"} <= set(wicket)
    out = tmp_path / "annotated.png"
    assert (
        run(
            "vision", "annotate", image, "--camera", camera, "--recipes", str(ROOT / "recipes"), "-o", str(out)
        ).returncode
        == 0
    )
    assert out.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "words", "code"),
    [
        (["vision", "measure-pin", "/nonexistent.png", "--camera", "config/camera-12mm.yaml"], "no such image file", 2),
        (
            ["vision", "measure-pin", "README.md", "--camera", "config/camera-12mm.yaml"],
            "not an image OpenCV can read",
            2,
        ),
        # a configuration file that cannot be read exits 78 (EX_CONFIG): systemd does not restart for it
        (["vision", "measure-pin", "x.png", "--camera", "/nonexistent.yaml"], "cannot read the file", 78),
        (
            ["vision", "find-wickets", "x.png", "--camera", "config/camera-12mm.yaml", "--recipes", "/nonexistent"],
            "expected a folder",
            78,
        ),
    ],
)
def test_bad_input_gives_one_line_and_no_traceback(args: list[str], words: str, code: int) -> None:
    result = run(*args)
    assert result.returncode == code
    assert words in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_corrupted_camera_file(tmp_path: Path) -> None:
    bad = tmp_path / "camera.yaml"
    bad.write_text("image_size: [1600, 1200]\ncamera_matrix: [[1, 0, 800], [0, 1, 600]]\n")
    result = run("vision", "measure-pin", "x.png", "--camera", str(bad))
    assert result.returncode == 78 and "camera_matrix" in result.stderr and str(bad) in result.stderr


def test_the_version_is_the_one_the_package_was_built_as() -> None:
    result = run("--version")
    built = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert result.returncode == 0 and result.stdout.strip() == f"wicket-cell {built}"


def test_unknown_command_lists_the_commands() -> None:
    result = run("frobnicate")
    assert result.returncode == 2 and "vision measure-pin" in result.stderr


def test_vision_commands_load_no_simulator() -> None:
    code = (
        "import sys, cell.cli, cell.cli.vision; "
        "assert not [m for m in sys.modules if m.startswith('simulators')], 'simulator loaded'"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 0, result.stderr
