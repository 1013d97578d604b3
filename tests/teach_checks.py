"""Teaching a wicket type with the robot, on the digital twin; run by tests/test_recipe_teach.py inside a
private network namespace.

The twin lays one still wicket of t-wide (new-types/: a type none of the shipped recipes has) at the teach
place of its cell.yaml, with the commissioning errors of seed 11 between the cell's files and its truth.
`recipe teach --config` must drive the arm round it and write a recipe; asked for a marker the wicket does
not carry it must refuse, naming the view and the teach place; `recipe check` must find the wicket with the
taught recipe in the views it saved. Prints one JSON object: what each command did and the twin's truth.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import yaml

from simulators.harness.run import TWIN_CONFIG
from simulators.netns import private
from simulators.process import simulator
from tests.sims import twin_truth, wicket_cell, wicket_cell_json
from vision.config import NEW_TYPES, load_recipe

TYPE = load_recipe(NEW_TYPES / "t-wide.yaml")
SEED = 11


def teach(output: Path, marker_id: int, *extra: str) -> tuple[int, dict | None, str]:
    return wicket_cell_json(
        "recipe",
        "teach",
        "--config",
        str(TWIN_CONFIG),
        "--marker",
        f"{TYPE.marker.dictionary}:{marker_id}:{TYPE.marker.size_mm:g}",
        "--name",
        TYPE.name,
        "--number",
        str(TYPE.number),
        "--width-mm",
        str(TYPE.wicket.width_mm),
        "--length-mm",
        str(TYPE.wicket.length_mm),
        "-o",
        str(output),
        *extra,
    )


def main() -> int:
    assert private(), "run me inside unshare -n"
    out: dict = {}
    with (
        tempfile.TemporaryDirectory() as folder,
        simulator(
            "cell",
            "--types",
            str(NEW_TYPES),
            "--pallet",
            f"1:{TYPE.name}",
            "--still",
            "--seed",
            str(SEED),
            "--speedup",
            "10",
        ),
    ):
        work = Path(folder)
        out["truth"] = twin_truth()["wickets"]
        taught = work / "taught.yaml"
        out["teach"] = teach(taught, TYPE.marker.id, "--save", str(work / "views"), "--annotate", str(work / "shown"))
        out["recipe"] = yaml.safe_load(taught.read_text()) if taught.exists() else None
        out["saved"] = sorted(path.name for path in (work / "views").glob("*.png"))
        out["annotated"] = sorted(path.name for path in (work / "shown").glob("*.png"))
        views = sorted(str(path) for path in (work / "views").glob("*.png"))
        camera = TWIN_CONFIG.parent / "camera-8mm.yaml"  # the cell's camera file: what the views were taken with
        checked = wicket_cell("recipe", "check", str(taught), *views, "--camera", str(camera))
        out["check"] = [checked.returncode, checked.stdout, checked.stderr[-3000:]]
        out["wrong_marker"] = teach(work / "wrong.yaml", TYPE.marker.id + 50)
        out["wrong_written"] = (work / "wrong.yaml").exists()
    print(json.dumps({"teach": out}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
