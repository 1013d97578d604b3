"""The daemon under faults on the digital twin: each injected fault ends in its defined state with its
alarm and is recovered from the PLC; kill -9 at random moments loses nothing and picks nothing twice;
a SIGTERM with the devices gone still ends the daemon."""

from __future__ import annotations

import math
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
    assert math.isnan(gone["safety_modes"][-1]) and None not in gone["safety_modes"]  # the status answered each time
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
