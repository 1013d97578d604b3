"""`wicket-cell journal` and `wicket-cell status` as a person uses them: filters, CSV, clear errors."""

from __future__ import annotations

import csv
import io
import json
import re
import subprocess
import sys

import pytest

from cell.cli import main
from cell.journal import Journal
from tests.sims import ROOT


@pytest.fixture()
def journal(tmp_path):
    journal = Journal(tmp_path / "journal.sqlite")
    for seq in (1, 2):
        pallet = journal.pallet_started(plc_seq=seq)
        for outcome in ("delivered", "skipped: a pin was not found", "failed: camera timeout"):
            wicket = journal.wicket_found(pallet, "s2-small", [1.0, 2.0, 3.0])
            journal.pick_ended(
                journal.pick_started(pallet, wicket), outcome, 8.5 if outcome == "delivered" else None, 3
            )
        journal.pallet_ended(pallet, "complete")
    for alarm in (0, 45, 45, 0, 61):
        journal.event("state", state="HELD" if alarm == 45 else "EXECUTE", mode="PRODUCTION", alarm=alarm)
    journal.close()
    return tmp_path / "journal.sqlite"


def test_picks_filtered_by_pallet_and_result_as_csv(journal, capsys) -> None:
    assert main(["journal", "picks", "--journal", str(journal), "--pallet", "2", "--result", "skipped", "--csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert [(r["pallet_id"], r["outcome"]) for r in rows] == [("2", "skipped: a pin was not found")]
    assert rows[0]["started"].endswith("+00:00")  # times in ISO 8601


def test_alarms_list_each_alarm_once_when_raised(journal, capsys) -> None:
    assert main(["journal", "alarms", "--journal", str(journal)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["id", "at", "state", "mode", "alarm"]
    assert [line.split()[-1] for line in lines[1:]] == ["45", "61"]


def test_the_table_and_the_limit(journal, capsys) -> None:
    assert main(["journal", "pallets", "--journal", str(journal), "--limit", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[1].split()[:2] == ["2", "2"]  # the newest pallet only


def test_bad_input_is_named(journal, tmp_path, capsys) -> None:
    assert main(["journal", "picks", "--journal", str(tmp_path / "none.sqlite")]) == 2
    assert "none.sqlite: no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["journal", "picks", "--journal", str(journal), "--since", "yesterday"])
    assert "--since: expected an ISO date or time" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["journal", "pallets", "--journal", str(journal), "--result", "delivered"])
    assert "--result filters picks only" in capsys.readouterr().err
    assert main(["journal", "picks", "--journal", str(journal), "--since", "1h", "--result", "delivered"]) == 0
    assert capsys.readouterr().out.count("delivered") == 2


def test_status_of_a_cell_that_does_not_answer(capsys) -> None:
    assert main(["status", "--url", "http://127.0.0.1:9", "--timeout-s", "1"]) == 2
    assert "the cell does not answer at http://127.0.0.1:9/status" in capsys.readouterr().err


def test_what_a_library_prints_on_the_daemons_descriptors_becomes_a_json_event() -> None:
    """ur-rtde's C++ writes to file descriptors 1 and 2 itself; the daemon's log must stay JSON lines."""
    script = (
        "import os, time, structlog\n"
        "from cell.logs import configure_logging, wrap_foreign_output\n"
        "configure_logging(json=True)\n"
        "wrap_foreign_output()\n"
        "os.write(2, b'RTDEControlInterface: RTDE control script is not running!\\n')\n"
        "os.write(1, b'printed on stdout\\n')\n"
        "structlog.get_logger('t').info('own_event')\n"
        "time.sleep(0.5)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout == ""
    events = [json.loads(line) for line in done.stderr.splitlines()]
    assert {e["event"] for e in events} == {"library_output", "own_event"}
    assert sorted(e["line"] for e in events if e["event"] == "library_output") == [
        "RTDEControlInterface: RTDE control script is not running!",
        "printed on stdout",
    ]


def test_the_unit_does_not_restart_a_cell_whose_configuration_is_invalid() -> None:
    """A bad cell.yaml exits 78 (EX_CONFIG, tests/test_cell_config.py): restarting every RestartSec would
    mend nothing and fill the journal, so the unit names 78 among the statuses it does not restart for."""
    unit = (ROOT / "deploy" / "wicket-cell.service").read_text()
    assert re.search(r"^Restart=on-failure$", unit, re.M)
    assert re.search(r"^RestartPreventExitStatus=.*\b78\b", unit, re.M)


def test_the_status_for_a_person_says_the_safety_mode_is_not_known_while_the_arm_is_unreachable() -> None:
    from cell.cli.status import describe

    document = {
        "ok": True,
        "problems": [],
        "state": "EXECUTE",
        "mode": "PRODUCTION",
        "alarm": 0,
        "counters": {"delivered": 1, "skipped": 0, "failed": 0},
        "last_cycle": None,
        "robot_safety_mode": None,  # /status sends null while the arm cannot be reached
        "plc_heartbeat_age_s": 0.2,
        "journal": "journal.sqlite",
        "journal_bytes": 1000,
        "failed_captures_bytes": 0,
        "disk_free_mb": 900.0,
        "disk_low": False,
        "journal_on_reserve": False,
        "journal_unwritten": 0,
        "uptime_s": 10.0,
    }
    assert "robot       safety mode not known (the arm unreachable)" in describe(document)
    assert "robot       safety mode 1" in describe({**document, "robot_safety_mode": 1.0})


def test_the_unit_gives_the_gige_camera_its_receive_path_and_the_sysctl_its_buffer() -> None:
    """Aravis's packet socket needs CAP_NET_RAW, given to the unprivileged user and nothing more; the UDP
    fallback needs a receive buffer that holds the widest frame the driver allocates for."""
    from drivers.gige import WIDEST_PIXEL_BYTES
    from vision.config import load_camera

    unit = (ROOT / "deploy" / "wicket-cell.service").read_text()
    assert re.search(r"^User=wicket-cell$", unit, re.M)
    assert re.search(r"^AmbientCapabilities=CAP_NET_RAW$", unit, re.M)
    assert re.search(r"^CapabilityBoundingSet=CAP_NET_RAW$", unit, re.M)
    sysctl = (ROOT / "deploy" / "99-wicket-cell-gige.conf").read_text()
    (rmem_max,) = re.findall(r"^net\.core\.rmem_max = (\d+)$", sysctl, re.M)
    width, height = load_camera(ROOT / "config" / "camera-8mm.yaml").image_size
    assert int(rmem_max) >= width * height * WIDEST_PIXEL_BYTES
