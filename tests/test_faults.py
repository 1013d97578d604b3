"""The daemon under faults on the digital twin: each injected fault ends in its defined state with its
alarm and is recovered from the PLC; the line's pallet exchanged out of the pallet zone ends the old
pallet (abandoned, with what was delivered from it) and the cell starts the new one at its next entry,
one pulled out under the tool stops the arm and holds (63); kill -9 at random moments loses nothing and
picks nothing twice; a SIGTERM with the devices gone still ends the daemon."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.sims import ON_THE_TWIN, ROOT, run_privately

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def checks() -> dict:
    return run_privately("tests.fault_checks", "outcome", timeout_s=900)


@pytest.fixture(scope="module")
def outcome(checks) -> dict:
    return checks["outcome"]


def test_each_fault_reaches_its_defined_state_and_alarm_and_recovers(outcome) -> None:
    seen = {
        (i["fault"], i["phase"]): (i["seen_phase"], i["state"], i["alarm"], i["recovered"])
        for i in outcome["injections"]
    }
    assert seen[("disk_full", "approach")] == ("approach", "HELD", 70, True)  # the journal could not be written
    assert seen[("plc_silent", "shots")] == (
        "shots",
        "ABORTED",
        48,
        True,
    )  # no heartbeat seen: the interlocks cannot be trusted
    assert seen[("watchdog_expired", "transfer")] == ("transfer", "HELD", 44, True)  # the program stopped mid-move
    # the pitch axis' drive faulted as the arm went down: the cell holds (the fingers may not stand where
    # planned), Unhold resets the drive and the pick goes on
    assert seen[("axis_drive_fault", "approach")] == ("approach", "HELD", 49, True)


def test_a_pallet_exchanged_out_of_the_zone_is_ridden_out_and_one_pulled_under_the_tool_holds_with_alarm_63(
    outcome,
) -> None:
    seen = [
        (i["fault"], i["phase"], i["seen_phase"], i["state"], i["alarm"], i["recovered"])
        for i in outcome["injections"]
        if i["fault"].startswith("pallet_")
    ]
    assert seen == [
        ("pallet_exchanged", "transfer", "transfer", "EXECUTE", 0, True),
        ("pallet_exchanged", "place", "place", "EXECUTE", 0, True),
        ("pallet_pulled", "recentering", "recentering", "HELD", 63, True),
        ("pallet_pulled", "approach", "approach", "HELD", 63, True),
        ("pallet_pulled", "grip", "grip", "HELD", 63, True),
    ]


def test_each_pallet_the_line_took_away_ends_abandoned_with_what_was_delivered_from_it(outcome) -> None:
    pallets = outcome["journal_pallets"]
    # Each pallet the line brought after one was pulled is a new pallet in the journal: the cell waited for it.
    # An exchange the line makes while the cell is away at the conveyor may be followed by the next before
    # the cell is back (a slow machine): the cell then sees only the later pallet, as a cell on a line would.
    seqs = [p["plc_seq"] for p in pallets]
    assert seqs[0] == 1 and seqs[-1] == 6 and seqs == sorted(set(seqs)) and len(seqs) >= 5
    assert [p["status"] for p in pallets] == ["abandoned"] * (len(pallets) - 1) + ["complete"]
    assert all(p["delivered"] is not None and p["wickets_left"] is not None for p in pallets)
    assert sum(p["delivered"] for p in pallets) == outcome["journal_delivered"] == outcome["deliveries"]


def test_the_kills_restart_where_the_cell_was(outcome) -> None:
    kills = outcome["kills"]
    assert len(kills) == 2
    for kill in kills:
        restarted, alarm = kill["restarted_in"]
        assert restarted in ("STOPPED", "HELD"), kill  # every restart waits for the PLC
        assert (restarted == "HELD") == kill["held"] and (alarm == 51) == kill["held"], kill  # a wicket held: alarm 51


def test_after_everything_the_pallet_is_done_and_the_record_whole(outcome) -> None:
    assert outcome["end_state"] == "COMPLETE"
    assert outcome["delivered_twice"] == [] and outcome["lost"] == 0 and outcome["touches"] == 0
    assert outcome["deliveries"] >= 1 and outcome["journal_delivered"] == outcome["deliveries"]  # no record lost
    assert outcome["picks_open"] == 0 and outcome["integrity"] == "ok"
    assert outcome["sound"]


def test_sigterm_with_the_devices_gone_exits_before_systemd_would_kill_it(checks) -> None:
    gone = checks["devices_gone"]
    assert (gone["working"], gone["phase"]) == ("EXECUTE", "recentering")
    # the status answered each time, in JSON a strict parser takes: the mode not known is null, not NaN
    assert gone["safety_modes"][-1] is None and "no answer" not in gone["safety_modes"]
    assert gone["exit_code"] == 0, gone  # None: still running after TimeoutStopSec


def test_bench_faults_refuses_a_fault_or_phase_it_does_not_know() -> None:
    for option, value, said in (("--faults", "flood", "no fault 'flood'"), ("--phases", "lunch", "no phase 'lunch'")):
        result = subprocess.run(
            [sys.executable, "-m", "cell.cli", "bench", "faults", option, value],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 2 and said in result.stderr
