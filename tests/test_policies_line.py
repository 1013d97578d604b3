"""The policies of cell.yaml for the line (PLC heartbeat, conveyor, pallet, refused commands, modes) and for
markers of no known type, on the digital twin (tests/policy_checks.py drives the scenarios; the cell's own
devices' are in tests/test_policies.py)."""

from __future__ import annotations

import pytest

from tests.policy_checks import DELIVERED, LINE_SCENARIOS, ended, scenario
from tests.sims import ON_THE_TWIN, run_privately

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def seen() -> dict:
    return run_privately("tests.policy_checks", "scenarios", *LINE_SCENARIOS, timeout_s=1500)["scenarios"]


def test_a_lost_plc_heartbeat_aborts_and_clear_and_reset_recover(seen) -> None:
    s = scenario(seen, "heartbeat_lost")
    assert (s["aborted"], s["alarm"]) == ("ABORTED", 48)
    assert (s["cleared"], s["reset"]) == ("STOPPED", "IDLE")


def test_a_conveyor_not_ready_suspends_and_the_cell_unsuspends_by_itself(seen) -> None:
    s = scenario(seen, "conveyor_not_ready")
    assert (s["suspended"], s["alarm"]) == ("SUSPENDED", 61)
    assert s["carrying"]  # the wicket waited in the gripper, the arm told of its weight ...
    assert s["payload_carrying"] == pytest.approx(1.5 + 3.5) and s["payload_end"] == pytest.approx(1.5)
    assert "UNSUSPENDING" in s["history"] and s["end"] == "COMPLETE", ended(s)
    assert s["deliveries"] == DELIVERED and s["drops"] == 0  # ... and was hung on the conveyor once it was ready
    assert [r["outcome"] for r in s["results"]].count(
        "delivered"
    ) == DELIVERED  # the waiting pick ended delivered, not failed
    assert not any(r["outcome"].startswith("failed") for r in s["results"])


def test_no_pallet_suspends_and_a_pallet_in_place_unsuspends(seen) -> None:
    s = scenario(seen, "pallet_gone")
    assert (s["suspended"], s["alarm"]) == ("SUSPENDED", 62)
    assert s["end"] == "COMPLETE" and s["deliveries"] == DELIVERED, ended(s)


def test_commands_the_state_does_not_allow_are_refused_with_result_1(seen) -> None:
    s = scenario(seen, "commands_refused")
    assert s["answers"] == {
        "Unhold in Stopped": 1,
        "Start in Stopped": 1,
        "Clear in Stopped": 1,
        "Reset in Stopped": 0,
        "Reset in Idle": 1,
        "Unsuspend in Idle": 1,
    }
    assert s["state_after"] == "STOPPED"


def test_a_marker_of_no_known_type_is_skipped_or_holds_by_policy(seen) -> None:
    skipped = scenario(seen, "marker_skipped")
    assert any("id 200 names no known recipe" in r["outcome"] for r in skipped["results"])
    assert skipped["end"] == "COMPLETE" and skipped["deliveries"] == DELIVERED, ended(skipped)
    held = scenario(seen, "marker_held")
    assert (held["end"], held["alarm"]) == ("HELD", 32) and held["deliveries"] == 0


def test_manual_moves_nothing_and_maintenance_picks_one_wicket_per_start(seen) -> None:
    s = scenario(seen, "modes")
    assert s["manual"] == "COMPLETE" and s["manual_moves"] == 0
    assert s["maintenance"] == "COMPLETE" and s["delivered_one_start"] == 1
