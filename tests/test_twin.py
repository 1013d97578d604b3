"""The digital twin end to end, through the real clients only, inside a private network namespace."""

from __future__ import annotations

import pytest

from tests.sims import ON_THE_TWIN, run_privately

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def observed() -> dict:
    return run_privately("tests.twin_checks", "measure", timeout_s=600)


def test_a_pin_seen_through_ur_rtde_and_gige_is_measured_where_it_truly_is(observed) -> None:
    measure = observed["measure"]
    assert measure["pins"] >= 1
    assert max(abs(e) for e in measure["error_mm"]) < 1.0  # pin top, pallet frame, against the twin's truth
    assert measure["light_off_after"]  # the ring light was on for the capture only


def test_the_gripper_holds_a_wicket_only_on_its_true_gripping_points(observed) -> None:
    grip = observed["grip"]
    assert grip["held"] == [True, True] and grip["wicket"] is not None
    assert all(max(abs(c) for c in error) <= 5.0 for error in grip["errors_mm"])
    assert not observed["still_on_pallet"]  # it travels with the tool


def test_a_wicket_hung_long_side_out_on_the_holders_is_delivered(observed) -> None:
    assert len(observed["deliveries"]) == 1 and observed["drops"] == []
    delivery = observed["deliveries"][0]
    assert max(delivery["pin_errors_mm"]) <= 10.0 and delivery["long_side_out_error_deg"] <= 20.0


def test_touching_a_pallet_wall_is_a_protective_stop_and_recovers(observed) -> None:
    assert observed["wall"] == "ProtectiveStop"
    (touch,) = observed["collisions"]
    assert "touched the pallet wall (x = 0) (the TCP at " in touch
    assert observed["recovered"]


def test_a_new_pallet_from_the_plc_replaces_the_world(observed) -> None:
    assert observed["pallets"] == 2 and observed["new_pallet_wickets"] > 0
