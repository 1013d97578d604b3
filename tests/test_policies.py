"""Every policy of cell.yaml on the digital twin: each fault ends in its PackML state with its alarm
code, and the PLC's commands bring the cell back (tests/policy_checks.py drives the scenarios)."""

from __future__ import annotations

import pytest

from tests.sims import run_privately


@pytest.fixture(scope="module")
def seen() -> dict:
    return run_privately("tests.policy_checks", "scenarios", timeout_s=1500)["scenarios"]


def scenario(seen: dict, name: str) -> dict:
    observed = seen[name]
    assert "error" not in observed, observed.get("error")
    return observed


def states(observed: dict) -> list[str]:
    return [state for state, _ in observed["seen"]]


def test_a_grip_not_verified_is_let_go_measured_again_and_retried(seen) -> None:
    s = scenario(seen, "grip_retried")
    assert s["end"] == "COMPLETE" and "HELD" not in s["history"]
    assert [r["grip_attempts"] for r in s["results"] if r["outcome"] == "delivered"][0] == 2
    assert s["deliveries"] == 2 and s["takeable_left"] == 0 and s["collisions"] == []


def test_a_grip_not_verified_twice_holds_the_cell_and_unhold_carries_on(seen) -> None:
    s = scenario(seen, "grip_held")
    assert (s["held"], s["alarm"]) == ("HELD", 50)
    assert [r["outcome"] for r in s["results"]].count("failed: gripper: no pin in either finger after 1 s") == 1
    assert s["end"] == "COMPLETE" and s["alarm_after"] == 0
    assert s["deliveries"] == 2 and s["takeable_left"] == 0


def test_a_protective_stop_holds_and_unhold_runs_the_recovery(seen) -> None:
    s = scenario(seen, "protective_stop")
    assert (s["held"], s["alarm"]) == ("HELD", 45)
    assert "UNHOLDING" in s["history"] and s["end"] == "COMPLETE" and s["deliveries"] == 2


def test_an_emergency_stop_aborts_and_clears_only_once_released(seen) -> None:
    s = scenario(seen, "emergency_stop")
    assert (s["aborted"], s["alarm"]) == ("ABORTED", 46)
    assert s["while_pressed"] == "ABORTED"  # Clear tried the recovery and failed back into Aborted
    assert s["history"].count("CLEARING") == 2
    assert s["cleared"] == "STOPPED" and s["end"] == "COMPLETE"


def test_a_lost_plc_heartbeat_aborts_and_clear_and_reset_recover(seen) -> None:
    s = scenario(seen, "heartbeat_lost")
    assert (s["aborted"], s["alarm"]) == ("ABORTED", 48)
    assert (s["cleared"], s["reset"]) == ("STOPPED", "IDLE")


def test_a_conveyor_not_ready_suspends_and_the_cell_unsuspends_by_itself(seen) -> None:
    s = scenario(seen, "conveyor_not_ready")
    assert (s["suspended"], s["alarm"]) == ("SUSPENDED", 61)
    assert s["carrying"]  # the wicket waited in the gripper, the arm told of its weight ...
    assert s["payload_carrying"] == pytest.approx(1.5 + 3.5) and s["payload_end"] == pytest.approx(1.5)
    assert "UNSUSPENDING" in s["history"] and s["end"] == "COMPLETE"
    assert s["deliveries"] == 2 and s["drops"] == 0  # ... and was hung on the conveyor once it was ready
    assert [r["outcome"] for r in s["results"]].count("delivered") == 2  # the waiting pick ended delivered, not failed
    assert not any(r["outcome"].startswith("failed") for r in s["results"])


def test_no_pallet_suspends_and_a_pallet_in_place_unsuspends(seen) -> None:
    s = scenario(seen, "pallet_gone")
    assert (s["suspended"], s["alarm"]) == ("SUSPENDED", 62)
    assert s["end"] == "COMPLETE" and s["deliveries"] == 2


def test_a_camera_that_times_out_is_retried_then_holds(seen) -> None:
    s = scenario(seen, "camera_timeout")
    assert (s["held"], s["alarm"]) == ("HELD", 42)
    assert s["end"] == "COMPLETE" and s["deliveries"] == 2


def test_the_calibration_check_refuses_production_with_a_shifted_hand_eye(seen) -> None:
    s = scenario(seen, "calibration_off")
    assert (s["production"], s["alarm"]) == ("ABORTED", 20)
    assert 4.0 < s["error_mm"] < 6.0  # the 5 mm shift, seen on the reference marker
    assert s["maintenance"] == "IDLE"  # where the calibration routines run


def test_commands_the_state_does_not_allow_are_refused_with_result_1(seen) -> None:
    s = scenario(seen, "commands_refused")
    assert s["answers"] == {"Unhold in Stopped": 1, "Start in Stopped": 1, "Clear in Stopped": 1, "Reset in Stopped": 0,
                            "Reset in Idle": 1, "Unsuspend in Idle": 1}
    assert s["state_after"] == "STOPPED"


def test_a_marker_of_no_known_type_is_skipped_or_holds_by_policy(seen) -> None:
    skipped = scenario(seen, "marker_skipped")
    assert any("id 200 names no known recipe" in r["outcome"] for r in skipped["results"])
    assert skipped["end"] == "COMPLETE" and skipped["deliveries"] == 2
    held = scenario(seen, "marker_held")
    assert (held["end"], held["alarm"]) == ("HELD", 32) and held["deliveries"] == 0


def test_manual_moves_nothing_and_maintenance_picks_one_wicket_per_start(seen) -> None:
    s = scenario(seen, "modes")
    assert s["manual"] == "COMPLETE" and s["manual_moves"] == 0
    assert s["maintenance"] == "COMPLETE" and s["delivered_one_start"] == 1
