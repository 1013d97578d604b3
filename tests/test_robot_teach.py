"""`recipe teach --config`: the robot takes the views round a wicket of a type none of the shipped recipes
has, on the digital twin (tests/teach_checks.py, in a private network namespace)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sims import ON_THE_TWIN, run_privately
from tests.teach_checks import TYPE
from vision.geometry import apply_transform, invert_transform

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def observed() -> dict:
    return run_privately("tests.teach_checks", "teach", timeout_s=600)["teach"]


def _true_layout(wicket: dict) -> dict[str, float]:
    """a, b and the height of the twin's wicket: its pins' tops in its marker frame (vision/teach.py)."""
    to_marker = invert_transform(np.array(wicket["T_pallet_marker"]))
    plus, minus = (apply_transform(to_marker, np.array(pin["top_center_mm"])) for pin in wicket["pins"])
    return {"a_mm": (plus[0] - minus[0]) / 2, "b_mm": -(plus[1] + minus[1]) / 2, "height_mm": (plus[2] + minus[2]) / 2}


def test_the_twin_lays_one_wicket_of_the_new_type(observed) -> None:
    (wicket,) = observed["truth"]
    assert wicket["recipe"] == TYPE.name


def test_the_robot_taught_the_type_within_the_targets(observed) -> None:
    code, report, errors = observed["teach"]
    assert code == 0, errors
    truth = _true_layout(observed["truth"][0])
    pins = observed["recipe"]["pins"]
    assert abs(pins["a_mm"] - truth["a_mm"]) <= 1.5
    assert abs(pins["b_mm"] - truth["b_mm"]) <= 1.5
    assert abs(pins["height_mm"] - truth["height_mm"]) <= 3.0
    assert observed["recipe"]["marker"]["id"] == TYPE.marker.id and observed["recipe"]["number"] == TYPE.number
    assert report["unreachable"] == [] and len(report["values"]["a_mm"]["per_image"]) == 3


def test_the_views_differ(observed) -> None:
    """Turned and tilted round the wicket: the pins' spots differ between the views by more than noise."""
    _, report, _ = observed["teach"]
    heights = report["values"]["height_mm"]["per_image"]
    assert report["values"]["a_mm"]["spread"] > 0.0 and max(heights) > min(heights)
    assert observed["saved"] == ["teach-00.png", "teach-01.png", "teach-02.png"]
    assert observed["annotated"] == ["teach-00-taught.png", "teach-01-taught.png", "teach-02-taught.png"]


def test_recipe_check_finds_the_wicket_in_the_saved_views(observed) -> None:
    code, out, errors = observed["check"]
    assert code == 0, errors
    assert out.count(f"found {TYPE.name} (marker {TYPE.marker.id})") == 3


def test_a_marker_the_wicket_does_not_carry_is_refused_naming_the_teach_place(observed) -> None:
    code, report, errors = observed["wrong_marker"]
    assert code == 2 and report is None
    assert f"over-teach-place: marker DICT_4X4_250 id {TYPE.marker.id + 50} not found" in errors
    assert "teach.look_at_mm [565.0, 365.0, 80.0]" in errors
    assert not observed["wrong_written"]
