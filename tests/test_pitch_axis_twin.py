"""A gripper with a pitch axis on the twin: the cell homes the drive, sets the spacing for each grip and
takes wickets whose pins stand farther off the recipe's spacing than fixed fingers reach."""

from __future__ import annotations

import pytest

from tests.sims import run_apart

RECIPE_SPACING_MM, CAPTURE_TOLERANCE_MM = 520.0, 5.0


@pytest.fixture(scope="module")
def run() -> dict:
    return run_apart("tests.axis_checks", "fixed", timeout_s=900)


def test_both_grippers_work_the_pallet_to_complete_without_a_touch_or_a_one_pin_grip(run) -> None:
    for gripper in ("fixed", "axis"):
        judged = run[gripper]
        assert judged["end_state"] == "COMPLETE", (gripper, judged["outcomes"])
        assert judged["touches"] == [] and judged["zone_violations"] == [], gripper
        assert all(g["held"] in ([True, True], [False, False]) for g in judged["grips"]), (gripper, judged["grips"])
        assert judged["drops"] == [], (gripper, judged["drops"])


def test_the_axis_delivers_the_wickets_fixed_fingers_cannot_take(run) -> None:
    fixed, axis = run["fixed"], run["axis"]
    assert fixed["takeable"] == 0 and fixed["delivered_spacings_mm"] == []
    assert axis["takeable"] == 2 and len(axis["delivered_spacings_mm"]) == 2, axis["outcomes"]
    assert all(abs(s - RECIPE_SPACING_MM) > 2 * CAPTURE_TOLERANCE_MM for s in axis["delivered_spacings_mm"])
