"""The policies of cell.yaml for faults of the cell's own devices, on the digital twin: each ends in its
PackML state with its alarm code, and the PLC's commands bring the cell back (tests/policy_checks.py
drives the scenarios; the line's and the markers' are in tests/test_policies_line.py, so that the two
modules can run side by side)."""

from __future__ import annotations

import pytest

from cell.config import load_cell
from simulators.harness.run import TWIN_CONFIG
from tests.policy_checks import DELIVERED, DEVICE_SCENARIOS, ended, scenario, skips
from tests.sims import ON_THE_TWIN, run_privately

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def seen() -> dict:
    return run_privately("tests.policy_checks", "scenarios", *DEVICE_SCENARIOS, timeout_s=1500)["scenarios"]


def test_a_grip_not_verified_is_let_go_measured_again_and_retried(seen) -> None:
    s = scenario(seen, "grip_retried")
    assert s["end"] == "COMPLETE" and "HELD" not in s["history"], ended(s)
    assert [r["grip_attempts"] for r in s["results"] if r["outcome"] == "delivered"][0] == 2
    assert s["deliveries"] == DELIVERED and s["left"] == skips(s) and s["collisions"] == []


def test_a_grip_not_verified_twice_holds_the_cell_and_unhold_carries_on(seen) -> None:
    s = scenario(seen, "grip_held")
    assert (s["held"], s["alarm"]) == ("HELD", 50)
    timeout_s = load_cell(TWIN_CONFIG).file.gripper.close_timeout_s
    assert [r["outcome"] for r in s["results"]].count(
        f"failed: gripper: no pin in either finger after {timeout_s:g} s"
    ) == 1
    left = any(r["outcome"].startswith("skipped") for r in s["results"])
    assert s["end"] == "COMPLETE" and s["alarm_after"] == (80 if left else 0), ended(s)  # 80: wickets left
    assert s["deliveries"] == DELIVERED and s["left"] == skips(s)


def test_a_protective_stop_holds_and_unhold_runs_the_recovery(seen) -> None:
    s = scenario(seen, "protective_stop")
    assert (s["held"], s["alarm"]) == ("HELD", 45)
    assert "UNHOLDING" in s["history"] and s["end"] == "COMPLETE" and s["deliveries"] == DELIVERED, ended(s)


def test_an_emergency_stop_aborts_and_clears_only_once_released(seen) -> None:
    s = scenario(seen, "emergency_stop")
    assert (s["aborted"], s["alarm"]) == ("ABORTED", 46)
    assert s["while_pressed"] == "ABORTED"  # Clear tried the recovery and failed back into Aborted
    assert s["history"].count("CLEARING") == 2
    assert s["cleared"] == "STOPPED" and s["end"] == "COMPLETE", ended(s)


def test_a_camera_that_times_out_is_retried_then_holds(seen) -> None:
    s = scenario(seen, "camera_timeout")
    assert (s["held"], s["alarm"]) == ("HELD", 42)
    assert s["end"] == "COMPLETE" and s["deliveries"] == DELIVERED, ended(s)


def test_the_calibration_check_refuses_production_with_a_shifted_hand_eye(seen) -> None:
    s = scenario(seen, "calibration_off")
    assert (s["production"], s["alarm"]) == ("ABORTED", 20)
    assert 4.0 < s["error_mm"] < 6.0  # the 5 mm shift, seen on the reference marker
    assert s["maintenance"] == "IDLE"  # where the calibration routines run
