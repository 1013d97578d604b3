"""The long commands' progress line: on a terminal one line rewritten in place and the log in a file;
on a pipe the JSON log as every command writes it."""

from __future__ import annotations

import json
import os
import re
import select
import subprocess
import sys
import time
from pathlib import Path

from tests.sims import ROOT

READ_BOUND_S = 120.0  # generous: the command's own run is a few seconds
WORK = (
    "import sys, structlog\n"
    "from pathlib import Path\n"
    "from cell.logs import configure_logging\n"
    "from simulators import progress\n"
    "configure_logging()\n"
    "log_file = Path(sys.argv[1]) if sys.argv[1] else None\n"
    "with progress.shown('work', 3, 'steps', log_file, Path(sys.argv[2])):\n"
    "    progress.doing('counting')\n"
    "    for n in progress.each(range(3)):\n"
    "        progress.detail(f'at {n}', 0.5)\n"
    "        structlog.get_logger('cell.t').info('step_done', n=n)\n"
)


def _on_a_terminal(argv: list[str], cwd: Path) -> tuple[int, str, str]:
    """Exit status, stdout and what the terminal showed of `argv` run with stderr on a pseudo-terminal."""
    master, slave = os.openpty()
    process = subprocess.Popen(
        argv, cwd=cwd, stderr=slave, stdout=subprocess.PIPE, env={**os.environ, "PYTHONPATH": str(ROOT)}
    )
    os.close(slave)
    shown = b""
    deadline = time.monotonic() + READ_BOUND_S
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 1.0)
            if not ready:
                continue
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the last writer closed it (EIO on Linux)
                break
            if not chunk:
                break
            shown += chunk
        assert process.stdout is not None
        out = process.stdout.read().decode()
        return process.wait(timeout=30), out, shown.decode()
    finally:
        os.close(master)
        if process.poll() is None:
            process.kill()
            process.wait(timeout=30)


def _events(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line]


def test_on_a_terminal_one_line_is_rewritten_and_the_log_goes_to_a_file(tmp_path) -> None:
    log_file = tmp_path / "default.log"
    status, _, shown = _on_a_terminal([sys.executable, "-c", WORK, "", str(log_file)], tmp_path)
    assert status == 0
    assert "{" not in shown  # no JSON on the terminal
    drawn = [part for part in shown.split("\r\x1b[K") if part]
    elapsed = r"(\d+m)?\d+s elapsed"  # however slow the machine
    assert any(re.fullmatch(rf"work: 0/3 steps, {elapsed} \| counting", d) for d in drawn)
    assert any(re.fullmatch(rf"work: 1/3 steps, {elapsed}, about (\d+m)?\d+s left \| counting: at 1", d) for d in drawn)
    assert any(d.startswith("work: 3/3 steps") for d in drawn)
    assert drawn[-1] == f"log: {log_file}\r\n"  # the line cleared, then the log's path
    assert all("\n" not in d for d in drawn[:-1])  # each drawn over the last, never a line of its own
    events = _events(log_file.read_text())
    assert [e["n"] for e in events if e["event"] == "step_done"] == [0, 1, 2]
    assert events[-1]["event"] == "work_ended" and events[-1]["done"] == 3


def test_on_a_pipe_the_log_stays_on_stderr_as_json(tmp_path) -> None:
    unasked = tmp_path / "default.log"
    done = subprocess.run(
        [sys.executable, "-c", WORK, "", str(unasked)], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert "\r" not in done.stderr
    events = _events(done.stderr)
    assert [e["n"] for e in events if e["event"] == "step_done"] == [0, 1, 2]
    assert not unasked.exists()  # a file only where one is named
    named = tmp_path / "named.log"
    done = subprocess.run(
        [sys.executable, "-c", WORK, str(named), str(unasked)], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert [e["n"] for e in _events(named.read_text()) if e["event"] == "step_done"] == [0, 1, 2]
    events = _events(done.stderr)
    assert [e["n"] for e in events if e["event"] == "step_done"] == [0, 1, 2]
    assert events[-1]["event"] == "log_written" and events[-1]["file"] == str(named)


def test_bench_assignment_on_a_terminal_shows_its_progress_and_writes_its_log(tmp_path) -> None:
    from simulators.bench.assignment import LOG_FILE

    argv = ["bench", "assignment", "--pallets", "3", "--adversarial", "2", "--beyond", "1", "--workers", "1"]
    status, out, shown = _on_a_terminal([sys.executable, "-m", "cell.cli", *argv], tmp_path)
    assert status == 0, shown
    assert "Wrong in total: **0**." in out
    assert "{" not in shown
    drawn = [part for part in shown.split("\r\x1b[K") if part]
    assert any(d.startswith("bench assignment: 0/4 pallets") for d in drawn)
    assert any(d.startswith("bench assignment: 4/4 pallets") for d in drawn)
    assert drawn[-1] == f"log: {tmp_path / LOG_FILE}\r\n"
    events = _events((tmp_path / LOG_FILE).read_text())
    assert events[0]["event"] == "work_started" and events[0]["units"] == 4
    assert events[-1]["event"] == "work_ended" and events[-1]["done"] == 4
