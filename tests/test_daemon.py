"""`wicket-cell run` on the digital twin: systemd's notifications, HTTP health, status and metrics,
SIGTERM with a wicket in the gripper, and the restart that holds, hangs it and finishes the pallet."""

from __future__ import annotations

import csv
import io
import json
import re

import pytest

from tests.daemon_checks import RECIPE
from tests.sims import ON_THE_TWIN, run_privately

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def run() -> dict:
    return run_privately("tests.daemon_checks", "health", timeout_s=900)


def test_it_tells_systemd_it_is_ready_feeds_the_watchdog_and_says_it_is_stopping(run) -> None:
    heard = run["notifications"]
    assert "READY=1" in heard and "STOPPING=1" in heard
    assert heard.index("READY=1") < heard.index("WATCHDOG=1") < heard.index("STOPPING=1")
    assert (
        heard.count("STOPPING=1") == 3
    )  # the SIGTERM with the wicket held, after the last pallet, after the last start
    assert run["terminated"] == 0 and run["final_rc"] == 0


def test_health_and_status_answer_over_http(run) -> None:
    assert run["health"] == [200, {"ok": True, "problems": []}]
    first = run["first_status"]
    assert (first["state"], first["mode"], first["alarm"]) == ("STOPPED", "PRODUCTION", 0)
    assert first["counters"] == {"delivered": 0, "skipped": 0, "failed": 0} and first["last_cycle"] is None
    assert first["robot_safety_mode"] == 1.0 and first["plc_heartbeat_age_s"] < 3.0
    assert (first["journal_on_reserve"], first["journal_unwritten"]) == (False, 0)
    final = run["final_status"]
    assert final["state"] == "COMPLETE" and final["counters"]["delivered"] >= 1
    assert final["last_cycle"]["recipe"] == RECIPE and final["journal_bytes"] > first["journal_bytes"]


def test_the_metrics_count_what_the_cell_did_when_they_were_read(run) -> None:
    metrics, status = run["metrics"], run["suspended"]
    delivered = status["counters"]["delivered"]
    assert re.search(rf'^wicket_cell_picks_total{{result="delivered"}} {delivered}\.0$', metrics, re.M)
    assert re.search(rf"^wicket_cell_cycle_seconds_count {delivered}\.0$", metrics, re.M)
    assert re.search(r"^wicket_cell_captures_per_wicket_bucket{le=\"\+Inf\"} \d", metrics, re.M)
    for gauge in (
        "plc_heartbeat_age_seconds",
        "robot_safety_mode",
        "journal_bytes",
        "state",
        "alarm",
        "disk_free_bytes",
    ):
        assert re.search(rf"^wicket_cell_{gauge} [0-9.e+]+$", metrics, re.M), gauge


def test_sigterm_stops_the_cell_with_the_wicket_kept_in_the_gripper(run) -> None:
    assert (run["suspended"]["state"], run["suspended"]["alarm"]) == ("SUSPENDED", 61)  # the conveyor stopped
    assert run["held_at_term"] is not None and run["after_term"]["held"] == run["held_at_term"]
    assert run["after_term"]["drops"] == []


def test_the_restart_holds_with_alarm_51_and_unhold_hangs_the_wicket_then_finishes_the_pallet(run) -> None:
    assert (run["restarted"]["state"], run["restarted"]["alarm"]) == ("HELD", 51)
    delivered = [d["wicket"] for d in run["first_pallet"]["deliveries"]]
    assert run["held_at_term"] in delivered
    assert len(delivered) == len(set(delivered))  # nothing picked twice
    assert run["first_pallet"]["drops"] == [] and run["first_pallet"]["held"] is None
    # the fingers set the held pins where the cell planned before it stopped, not at the type's spacing
    (hung,) = [d for d in run["first_pallet"]["deliveries"] if d["wicket"] == run["held_at_term"]]
    assert hung["finger_spacing_mm"] == pytest.approx(run["held_pick"]["release_mm"], abs=0.5)


def test_the_next_pallet_is_a_new_one_in_the_journal_worked_to_complete(run) -> None:
    first, second = run["pallets"]
    assert (first["plc_seq"], first["status"]) == ("1", "complete") and (second["plc_seq"], second["status"]) == (
        "2",
        "complete",
    )
    assert run["truth"]["pallets"] == 2 and run["final_status"]["state"] == "COMPLETE"
    on_second = [d["wicket"] for d in run["truth"]["deliveries"][len(run["first_pallet"]["deliveries"]) :]]
    assert on_second and len(on_second) == len(set(on_second))


def test_the_journal_has_every_pick_ended_and_the_alarms_raised(run) -> None:
    code, text, errors = run["journal_csv"]
    assert code == 0, errors
    picks = list(csv.DictReader(io.StringIO(text)))
    assert all(p["ended"] for p in picks)  # no pick left open
    assert sum(p["outcome"] == "delivered" for p in picks) == len(run["truth"]["deliveries"])  # no record lost
    code, text, errors = run["alarms"]
    assert code == 0, errors
    assert re.search(r"SUSPENDING\s+PRODUCTION\s+61", text) and re.search(r"HELD\s+PRODUCTION\s+51", text)


def test_restarts_are_no_placements_for_the_plc_and_a_release_it_missed_is_told_at_start(run) -> None:
    assert run["plc_counted"] == len(run["truth"]["deliveries"])  # the conveyor indexed once per wicket, restarts none
    placed = run["released_unannounced"]
    assert placed["placed_seq_after"] == (placed["placed_seq_before"] + 1) % 65536 and placed["outcome"] == "delivered"


def test_status_prints_the_same_for_a_person(run) -> None:
    code, text, errors = run["status_text"]
    counters = run["final_status"]["counters"]
    assert code == 0, errors
    alarm = run["final_status"]["alarm"]
    assert alarm in (0, 80)  # 80: it ended its pallet with wickets it could not take
    assert "state       COMPLETE (PRODUCTION), alarm " + ("80 (WicketsLeft)" if alarm else "none") in text
    assert f"delivered {counters['delivered']}, skipped {counters['skipped']}, failed {counters['failed']}" in text


def test_every_log_line_is_json(run) -> None:
    lines = [line for line in run["log"].splitlines()[1:] if line]  # the first may be cut
    events = [json.loads(line) for line in lines]
    assert {"daemon_ready", "daemon_signal", "daemon_stopped", "packml_held_at_start"} <= {e["event"] for e in events}
    assert all(e["logger"] and e["level"] for e in events)  # the libraries' records named as the cell's own
