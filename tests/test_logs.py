"""What a person sees on stderr and in the journal: the libraries' records as JSON events beside the cell's
own, and each line's priority where stderr is the journal's stream."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tests.sims import ROOT

CONFIGURED_AS_THE_DAEMON = (  # as cell/daemon.py configures its log
    "from cell.logs import configure_logging, wrap_foreign_output\n"
    "configure_logging(json=True)\n"
    "wrap_foreign_output()\n"
)
CONFIGURED_AS_EVERY_COMMAND = "from cell.logs import configure_logging\nconfigure_logging()\n"
LOGS = (
    "import logging, os, time, structlog\n"
    "logging.getLogger('pymodbus.logging').warning('connection to %s lost', 'plc')\n"
    "logging.getLogger('asyncua.client').info('a library at work')\n"  # below WARNING: not shown
    "structlog.get_logger('cell.t').info('own_event', n=1)\n"
    "structlog.get_logger('cell.t').error('own_error')\n"
)
FOREIGN_OUTPUT = "os.write(2, b'RTDEControlInterface: RTDE control script is not running!\\n')\ntime.sleep(0.5)\n"


def _run(script: str, stderr_file: Path, env: dict[str, str] | None = None) -> list[str]:
    """The stderr lines of `python -c script`, its stderr the file (as systemd's journal stream is one descriptor)."""
    with stderr_file.open("w") as stderr:
        done = subprocess.run(
            [sys.executable, "-c", script],
            cwd=ROOT,
            stderr=stderr,
            stdout=subprocess.PIPE,
            env={**os.environ, **(env or {})},
            timeout=60,
        )
    assert done.returncode == 0, stderr_file.read_text()
    return stderr_file.read_text().splitlines()


def _journal_stream(path: Path) -> str:
    stat = os.stat(path)
    return f"{stat.st_dev}:{stat.st_ino}"


def test_a_library_record_comes_out_as_a_json_event_with_its_logger_and_level(tmp_path) -> None:
    for configured in (CONFIGURED_AS_EVERY_COMMAND, CONFIGURED_AS_THE_DAEMON):
        lines = _run(configured + LOGS, tmp_path / "stderr", {"JOURNAL_STREAM": ""})
        events = [json.loads(line) for line in lines]
        library = [e for e in events if e["logger"] == "pymodbus.logging"]
        assert len(library) == 1
        assert library[0]["event"] == "connection to plc lost" and library[0]["level"] == "warning"
        assert library[0]["timestamp"].endswith("Z")
        assert {(e["event"], e["logger"], e["level"]) for e in events if e["logger"] == "cell.t"} == {
            ("own_event", "cell.t", "info"),
            ("own_error", "cell.t", "error"),
        }
        assert not [e for e in events if e["logger"].startswith("asyncua")]  # a library's INFO stays out


def test_under_the_journal_each_line_starts_with_its_priority(tmp_path) -> None:
    stderr = tmp_path / "stderr"
    stderr.touch()
    lines = _run(CONFIGURED_AS_THE_DAEMON + LOGS + FOREIGN_OUTPUT, stderr, {"JOURNAL_STREAM": _journal_stream(stderr)})
    by_event = {}
    for line in lines:
        assert line.startswith("<") and line[2] == ">", line
        event = json.loads(line[3:])  # the rest is the JSON event as it always is
        by_event[event["event"]] = int(line[1])
    assert by_event == {"connection to plc lost": 4, "own_event": 6, "own_error": 3, "library_output": 4}


def test_a_terminal_or_a_file_never_sees_the_priority(tmp_path) -> None:
    """JOURNAL_STREAM is inherited by a child whose stderr went elsewhere: only the journal's own stream is prefixed."""
    other = tmp_path / "other"
    other.touch()
    for env in ({"JOURNAL_STREAM": ""}, {"JOURNAL_STREAM": _journal_stream(other)}):
        lines = _run(CONFIGURED_AS_THE_DAEMON + LOGS + FOREIGN_OUTPUT, tmp_path / "stderr", env)
        assert len(lines) == 4
        assert all(json.loads(line)["level"] for line in lines)


def test_a_refusal_of_the_command_line_is_an_error_in_the_journal(tmp_path) -> None:
    """The dispatcher's own message (a missing file, a bad cell.yaml under systemd) has the error's priority."""
    stderr = tmp_path / "stderr"
    stderr.touch()
    with stderr.open("w") as file:
        done = subprocess.run(
            [sys.executable, "-m", "cell.cli", "journal", "pallets", "--journal", str(tmp_path / "none.sqlite")],
            cwd=ROOT,
            stderr=file,
            env={**os.environ, "JOURNAL_STREAM": _journal_stream(stderr)},
            timeout=60,
        )
    assert done.returncode == 2
    assert stderr.read_text().startswith("<3>wicket-cell journal: ")
