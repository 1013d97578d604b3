"""The pick cycle on the digital twin: what the cell says it delivered, the twin must have seen delivered."""

from __future__ import annotations

import pytest

from tests.sims import ON_THE_TWIN, run_privately

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def run() -> dict:
    return run_privately("tests.pick_checks", "on_pallet", timeout_s=900)


def test_the_overview_finds_the_wickets_of_the_layer_in_its_planned_shots_and_reshoots_the_incomplete(run) -> None:
    shots, planned = run["overview_shots"], run["overview_planned"]  # the twin's plan: 3 x 2 shots
    assert planned == 6 and shots[:planned] == [f"overview-{k}" for k in range(1, planned + 1)]
    assert all(name.startswith("overview-reshoot") for name in shots[planned:])  # one per marker no shot completed
    assert run["overview_captures"] == len(shots)
    assert run["found"] + len(run["overview_skipped"]) >= run["on_pallet"] * 0.9
    assert all(
        outcome.startswith("skipped: a pin was not found in the overview") for outcome in run["overview_skipped"]
    )


def test_every_wicket_the_cell_delivered_the_twin_saw_hung_on_the_holders(run) -> None:
    delivered = [r for r in run["results"] if r["outcome"] == "delivered"]
    assert delivered, "nothing was delivered"
    assert len(run["truth"]["deliveries"]) == len(delivered)
    assert run["truth"]["drops"] == [] and run["truth"]["collisions"] == [] == run["truth"]["zone_violations"]
    assert all(max(d["pin_errors_mm"]) <= 10.0 for d in run["truth"]["deliveries"])


def test_no_grip_took_a_wrong_or_a_single_pin(run) -> None:
    assert run["truth"]["grips"], "no grip was tried"
    assert all(g["held"] == [True, True] and g["wicket"] is not None for g in run["truth"]["grips"])


def test_a_wicket_not_taken_is_skipped_with_its_reason(run) -> None:
    for result in run["results"]:
        assert (
            result["outcome"] == "delivered"
            or result["outcome"].startswith("skipped: ")
            and len(result["outcome"]) > 12
        )
        assert 2 <= result["captures"] <= 8  # two pins, re-centered at most three times each, one re-shoot each


def test_the_line_is_told_the_tool_left_the_pallet_zone_only_once_it_stands_above_it(run) -> None:
    from_close_ups = [r for r in run["results"] if r["outcome"].startswith("skipped: no gripper pose")]
    assert from_close_ups, "no wicket was skipped after its close-ups: the case is not exercised"
    assert run["pallet_left_at_z_mm"], "the pallet zone was never left"
    assert min(run["pallet_left_at_z_mm"]) >= run["transit_z_mm"] - 1.0


def test_leaning_pins_were_pushed_and_the_twin_saw_each_push(run) -> None:
    pushed = sum(r["pushes"] for r in run["results"])
    assert pushed >= 1, "no pin was pushed: the straightening is not exercised"
    assert len(run["truth"]["pushes"]) >= pushed  # the twin saw the fingers press the pins (and any brush besides)
    assert all(r["pushes"] <= 3 for r in run["results"])  # straightening.pushes_per_wicket


def test_a_joint_move_that_would_swing_the_tool_into_a_wall_goes_by_way_of_transit_height(run) -> None:
    swing = run["wall_swing"]
    assert swing["commands"][:3] == ["moveL", "moveJ", "moveL"]  # up, across, straight down: not the one joint move
    assert swing["touches"] == []
