"""`wicket-cell run` on the digital twin, run by tests/test_daemon.py inside a private network namespace.

The daemon runs under a stand-in for systemd's notification socket (READY, WATCHDOG, STOPPING are
read off it), serves its status, is stopped with SIGTERM while a wicket is in the gripper, and is
started again: it must hold with alarm 51, hang that wicket on Unhold and finish the pallet; then
the line brings the next pallet, and Reset and Start work it. Last, a start after a release the PLC
was not told of. Prints what it saw as one JSON object.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import traceback
from pathlib import Path

from cell.journal import Journal
from simulators.cell.twin import HOST, PLC_CONTROL_PORT, TWIN_CONTROL_PORT
from simulators.control import SimulatorControl
from simulators.harness.service import STATUS_URL, CellService
from simulators.netns import private
from simulators.process import simulator, wait_until
from simulators.ur.servers import CONTROL_PORT as UR_CONTROL_PORT
from tests.opcua_watch import OPCUA_ENDPOINT, OpcUaWatch
from tests.page_watch import PageWatch
from tests.sims import ROOT

RECIPE = "s6-xlarge"  # three wickets a layer
LOG_SHOWN = 6000  # characters of the daemon's log shown with a failure


def released_unannounced(service: CellService, plc: SimulatorControl, journal_file: Path, pallet_seq: int) -> dict:
    """As a kill -9 right after a release on the conveyor leaves it: the journal's pick at `placing`
    with the placed_seq the PLC still holds, the gripper empty. The daemon started again must tell
    the PLC of that wicket once, and end the pick delivered."""
    before = plc.state()["cell"]["placed_seq"]
    journal = Journal(journal_file)
    pallet = journal.pallet_started(pallet_seq)
    pick = journal.pick_started(pallet, journal.wicket_found(pallet, RECIPE, [500.0, 300.0, 90.0]))
    journal.pick_phase(pick, "placing", [500.0, 300.0, 60.0], turned=False, placed_seq=before)
    journal.close()
    service.start()
    wait_until(lambda: plc.state()["cell"]["placed_seq"] != before, 60, "the placed pulse", poll_s=0.1)
    service.wait_state(("STOPPED", "IDLE", "HELD", "ABORTED"), 30)
    after = plc.state()["cell"]["placed_seq"]
    service.terminate()
    reader = Journal(journal_file, readonly=True)
    (ended,) = reader.rows("picks", id=pick)
    reader.close()
    return {"placed_seq_before": before, "placed_seq_after": after, "outcome": ended["outcome"]}


def main() -> int:
    """Run the checks; where one fails, say how and show the daemon's log as it ended."""
    assert private(), "run me inside unshare -n"
    work = Path(tempfile.mkdtemp())
    try:
        return check(work)
    except Exception:
        traceback.print_exc()
        log = work / "daemon.log"
        print(
            "the daemon's log, as it ended:\n" + (log.read_text()[-LOG_SHOWN:] if log.exists() else "(none)"),
            file=sys.stderr,
        )
        return 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


def check(work: Path) -> int:
    journal_file = work / "state" / "journal.sqlite"
    notifications = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notifications.bind(str(work / "notify"))
    notifications.settimeout(0.1)
    heard: list[str] = []
    listening = threading.Event()

    def hear() -> None:  # as systemd does: read each notification as it comes
        while not listening.is_set():
            try:
                heard.extend(notifications.recv(4096).decode().splitlines())
            except TimeoutError:
                continue

    listener = threading.Thread(target=hear, daemon=True)
    listener.start()

    # speed-up 5: at 10, with the suite's other worker and a busy core beside it, the twin fell behind
    # (docs/testing.md, run 28). Three wickets a pallet: a held one, one before it and one after
    with simulator("cell", "--speedup", "5", "--pallet", f"1:{RECIPE}", "--seed", "24"):
        plc, twin = SimulatorControl(HOST, PLC_CONTROL_PORT), SimulatorControl(HOST, TWIN_CONTROL_PORT)
        service = CellService(
            work / "state", work / "daemon.log", env={"NOTIFY_SOCKET": str(work / "notify"), "WATCHDOG_USEC": "1000000"}
        )
        page = PageWatch(STATUS_URL + "/", ROOT / "build" / "page")  # the operator's page, in chromium
        try:
            service.start()
            page.start()
            health = service.get("/health")
            first_status = service.status()
            plc.request("command", name="Reset")
            service.wait_state(("IDLE",), 120)
            plc.request("command", name="Start")
            wait_until(lambda: len(twin.request("truth")["deliveries"]) >= 1, 300, "the first delivery", poll_s=0.1)
            plc.request("fault", name="conveyor_stopped")  # the next wicket waits in the gripper
            suspended = service.wait_state(("SUSPENDED",), 120)  # a wicket in the gripper, the conveyor not ready
            page.wait_shown("SUSPENDED")  # the operator's page shows it before the SIGTERM
            held_at_term = twin.request("truth")["held"]
            metrics = service.get("/metrics")
            terminated = service.terminate()
            after_term = twin.request("truth")
            reader = Journal(journal_file, readonly=True)
            held_pick = reader.open_pallet().pick_under_way  # how the cell planned to hang the held wicket
            reader.close()

            service.start()
            restarted = service.wait_state(("HELD", "STOPPED"), 60)
            plc.request("fault", name="conveyor_stopped", on=False)
            plc.request("command", name="Unhold")
            wait_until(
                lambda: len(twin.request("truth")["deliveries"]) > len(after_term["deliveries"]),
                120,
                "the held wicket hung",
                poll_s=0.1,
            )
            service.wait_state(("COMPLETE", "HELD", "ABORTED", "SUSPENDED"), 600)
            first_pallet = twin.request("truth")
            plc.request("pallet", action="arrive")  # the next pallet, as the line brings it
            wait_until(lambda: twin.request("truth")["pallets"] == 2, 60, "the next pallet", poll_s=0.2)
            opcua = OpcUaWatch(OPCUA_ENDPOINT)  # the PackML tags as a line's client sees the next pallet
            opcua.start()
            plc.request("command", name="Reset")
            service.wait_state(("IDLE",), 120)
            plc.request("command", name="Start")
            service.wait_state(("COMPLETE", "HELD", "ABORTED", "SUSPENDED"), 600)
            opcua_seen = opcua.stop(service.status()["state"])
            status_text = subprocess.run(
                [sys.executable, "-m", "cell.cli", "status", "--url", STATUS_URL],
                cwd=ROOT,
                capture_output=True,
                text=True,
            )
            final_status = service.status()
            page_seen = page.stop()
            final_rc = service.terminate()
            plc_counted = plc.state()["delivered"]
            truth = twin.request("truth")
            robot_events = SimulatorControl(HOST, UR_CONTROL_PORT).state()["events"]
            journal = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "cell.cli",
                    "journal",
                    "picks",
                    "--journal",
                    str(journal_file),
                    "--csv",
                    "--limit",
                    "0",
                ],
                cwd=ROOT,
                capture_output=True,
                text=True,
            )
            pallets = subprocess.run(
                [sys.executable, "-m", "cell.cli", "journal", "pallets", "--journal", str(journal_file), "--csv"],
                cwd=ROOT,
                capture_output=True,
                text=True,
            )
            alarms = subprocess.run(
                [sys.executable, "-m", "cell.cli", "journal", "alarms", "--journal", str(journal_file)],
                cwd=ROOT,
                capture_output=True,
                text=True,
            )
            placed = released_unannounced(service, plc, journal_file, truth["pallets"])
        finally:
            page.stop()
            service.close()
        for control in (plc, twin):
            control.close()
    listening.set()
    listener.join(timeout=2)
    print(
        json.dumps(
            {
                "health": [health[0], json.loads(health[1])] if health else None,
                "first_status": first_status,
                "metrics": metrics[1].decode() if metrics else "",
                "suspended": suspended,
                "held_at_term": held_at_term,
                "held_pick": held_pick,
                "terminated": terminated,
                "after_term": after_term,
                "notifications": heard,
                "restarted": restarted,
                "final_status": final_status,
                "final_rc": final_rc,
                "status_text": [status_text.returncode, status_text.stdout, status_text.stderr],
                "journal_csv": [journal.returncode, journal.stdout, journal.stderr],
                "alarms": [alarms.returncode, alarms.stdout, alarms.stderr],
                "first_pallet": {k: first_pallet[k] for k in ("deliveries", "drops", "held")},
                "truth": {k: truth[k] for k in ("deliveries", "drops", "grips", "held", "pallets", "collisions")},
                "robot_events": robot_events,
                "page": {**page_seen, "twin_wickets_left": len(truth["wickets"])},
                "plc_counted": plc_counted,
                "released_unannounced": placed,
                "pallets": list(csv.DictReader(io.StringIO(pallets.stdout)))
                if pallets.returncode == 0
                else pallets.stderr,
                "opcua": opcua_seen,
                "log": (work / "daemon.log").read_text()[-200_000:],
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
