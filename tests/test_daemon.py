"""`wicket-cell run` on the digital twin: systemd's notifications, HTTP health, status and metrics,
SIGTERM with a wicket in the gripper, and the restart that holds, hangs it and finishes the pallet; the
next pallet as a line's OPC UA client sees it."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import pytest

from cell.opcua import state_name
from drivers.plc_interface import State
from tests.daemon_checks import RECIPE
from tests.fleet_queries import metric_names, queries
from tests.opcua_watch import PACKML_TREE
from tests.page_watch import NOT_ANSWERING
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


def test_the_fleet_dashboard_reads_only_metrics_the_daemon_exports(run) -> None:
    exported = set(re.findall(r"^(wicket_cell_\w+?)(?:{| )", run["metrics"], re.M))
    read = set().union(*(metric_names(expression) for expression in queries()))
    assert len(read) >= 8 and read <= exported, read - exported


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


@pytest.fixture(scope="module")
def page(run) -> dict:
    """What the operator's page showed in chromium through the whole run (tests/page_watch.py)."""
    seen = run["page"]
    if "missing" in seen:
        pytest.skip(seen["missing"])
    assert seen["failure"] is None, seen["failure"]
    assert seen["errors"] == []  # the page's script threw nothing, logged no error
    return seen


def in_order(wanted: list[str], seen: list[str]) -> bool:
    remaining = iter(seen)
    return all(state in remaining for state in wanted)


def test_the_operators_page_shows_the_states_through_the_pallets_and_carries_on_through_the_restart(page) -> None:
    # The page lists every state entered, however short: working, the conveyor stopped, the daemon down
    # (SIGTERM), held with the wicket at the restart and working again, the pallet done, the next one.
    wanted = ["RESETTING", "IDLE", "STARTING", "EXECUTE", "SUSPENDING", "SUSPENDED", NOT_ANSWERING, "HELD"]
    wanted += ["UNHOLDING", "EXECUTE", "COMPLETING", "COMPLETE", "RESETTING", "IDLE", "STARTING", "EXECUTE"]
    wanted += ["COMPLETING", "COMPLETE"]
    assert in_order(wanted, page["states"]), page["states"]
    assert page["last"]["connection"] == "live"


def test_the_operators_page_shows_the_injected_faults_alarm_text_and_what_to_do(page, run) -> None:
    suspended = run["suspended"]
    assert suspended["alarm_text"] and suspended["alarm_text"] in page["alarm_texts"]
    action = page["alarm_actions"][page["alarm_texts"].index(suspended["alarm_text"])]
    assert action == f"What to do: {suspended['alarm_action']}" and "conveyor" in action
    for screenshot in page["screenshots"].values():
        assert Path(screenshot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(page["screenshots"]) == {"alarm", "end"}


def test_the_operators_page_maps_every_wicket_of_the_pallet(page, run) -> None:
    delivered = len(run["truth"]["deliveries"]) - len(run["first_pallet"]["deliveries"])
    on_the_second = delivered + page["twin_wickets_left"]  # taken off it, and still on it
    assert page["map_wickets"][str(run["truth"]["pallets"])] == on_the_second
    assert page["last"]["wickets"] == on_the_second and page["last"]["cycle_points"] >= 1


def test_a_line_client_over_opc_ua_sees_idle_execute_and_complete_pass_by_on_the_next_pallet(run) -> None:
    seen = run["opcua"]
    assert "error" not in seen, seen.get("error")
    numbers = seen["state_current"]
    complete, resetting, idle, starting, execute, completing = (
        int(s) for s in (State.COMPLETE, State.RESETTING, State.IDLE, State.STARTING, State.EXECUTE, State.COMPLETING)
    )
    assert numbers[:5] == [complete, resetting, idle, starting, execute]  # subscribed at the first pallet's end
    assert numbers[-2:] == [completing, complete] and seen["shown_at_stop"] == complete
    assert seen["current_state"] == [state_name(State(n)) for n in numbers]  # "Complete", "Resetting", "Idle", ...


def test_the_opc_ua_tags_are_the_cells_and_its_tree_has_packmls_browse_names(run) -> None:
    seen, final = run["opcua"], run["final_status"]
    assert seen["tree"] == PACKML_TREE
    values = seen["values"]
    assert values["Admin/ProdProcessedCount"] == final["counters"]["delivered"] > 0  # since the daemon's restart
    assert values["Admin/ProdDefectiveCount"] == sum(int(p["wickets_left"]) for p in run["pallets"])  # it ended both
    assert values["Admin/Alarm/ID"] == final["alarm"]
    assert (values["Admin/StopReason/ID"], values["Admin/StopReason/Message"]) == (
        0,
        "",
    )  # the Reset cleared alarm 51's
    assert values["Status/UnitModeCurrent"] == 1 and values["Status/EquipmentStarved"]  # Complete: nothing left to take
    assert values["Status/MachSpeed"] > 0 and values["Status/CurMachSpeed"] > 0  # it delivered in the last minutes
