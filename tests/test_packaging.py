"""An installed wheel, not only the source tree, finds the recipes and camera files it ships, and the
operator's page; installs are reproducible (bounded requirements, the pins the suite ran with)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from tests.sims import ROOT


def test_an_installed_wheel_finds_the_shipped_recipes_cameras_and_page(tmp_path: Path) -> None:
    source, wheels = tmp_path / "source", tmp_path / "wheels"  # a copy: the build writes into its tree
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(".*", "build", "*.egg-info", "__pycache__", "tests"))
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(source)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    # The dependencies from this environment; the project itself only from the wheel.
    Path(site, "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n", encoding="utf-8")
    (wheel,) = wheels.glob("wicket_cell-*.whl")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", str(wheel)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    probe = (
        "import vision; from vision.config import SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes; "
        "print(vision.__file__); print(SHIPPED_RECIPES); "
        "print(len(load_recipes(SHIPPED_RECIPES).recipes), load_camera(WIDE_CAMERA).image_size); "
        "import cell.operator_page as page; print(page.__file__); print(page.page_html() == PAGE)"
    )
    probe = f"PAGE = {(ROOT / 'cell' / 'page' / 'index.html').read_bytes()!r}; " + probe
    result = subprocess.run([str(python), "-c", probe], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    package, recipes, loaded, page, page_shipped = result.stdout.splitlines()
    assert Path(package).is_relative_to(venv) and Path(recipes) == venv / "share" / "wicket-cell" / "recipes"
    assert loaded == f"{len(list((ROOT / 'recipes').glob('*.yaml')))} (1600, 1200)"
    assert Path(page).is_relative_to(venv) and page_shipped == "True"


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    names = project["build-system"]["requires"] + project["project"]["dependencies"]
    return [Requirement(text) for text in names + project["project"]["optional-dependencies"]["test"]]


def _pins() -> dict[str, Version]:
    pins: dict[str, Version] = {}
    for line in (ROOT / "constraints.txt").read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            pins[canonicalize_name(name)] = Version(version)
    return pins


def test_every_dependency_has_an_upper_bound_and_a_pin_the_suite_ran_with_inside_it() -> None:
    """A release nobody ran the tests with (OpenCV 5 through an open bound) never arrives by itself."""
    pins = _pins()
    for requirement in _requirements():
        assert any(spec.operator in ("<", "<=", "==", "~=") for spec in requirement.specifier), requirement
        if requirement.name in ("setuptools", "wheel"):  # the build's own environment: pip takes no -c there
            continue
        pinned = pins.get(canonicalize_name(requirement.name))
        assert pinned is not None and requirement.specifier.contains(pinned), (requirement, pinned)


def test_make_installs_with_the_constraints() -> None:
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    installs = [line for line in makefile.splitlines() if "pip install" in line]
    assert installs and all("-c constraints.txt" in line for line in installs)
    assert "$(STAMP): pyproject.toml constraints.txt" in makefile  # a new pin rebuilds the environment
