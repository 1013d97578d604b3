"""A gripper with a pitch axis on the twin: the cell homes the drive, sets the spacing for each grip and
takes wickets whose pins stand farther off the recipe's spacing than fixed fingers could reach."""

from __future__ import annotations

import pytest

from tests.sims import ON_THE_TWIN, run_privately

pytestmark = ON_THE_TWIN
RECIPE_SPACING_MM, CAPTURE_TOLERANCE_MM = 190.0, 5.0


@pytest.fixture(scope="module")
def run() -> dict:
    return run_privately("tests.axis_checks", "axis", timeout_s=900)


def test_the_pallet_is_worked_to_complete_without_a_touch_or_a_one_pin_grip(run) -> None:
    assert run["end_state"] == "COMPLETE", run["outcomes"]
    assert run["touches"] == [] and run["zone_violations"] == []
    assert all(g["held"] in ([True, True], [False, False]) for g in run["grips"]), run["grips"]


def test_wickets_beyond_the_reach_of_fixed_fingers_are_delivered(run) -> None:
    """Fixed fingers at 190 mm take pins standing within 5 mm of it per finger; the axis takes the others."""
    beyond = [s for s in run["delivered_spacings_mm"] if abs(s - RECIPE_SPACING_MM) > 2 * CAPTURE_TOLERANCE_MM]
    assert beyond, run["delivered_spacings_mm"]
    assert len(run["delivered_spacings_mm"]) >= 5, run["outcomes"]
