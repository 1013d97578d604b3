"""`wicket-cell bench realtime`'s own parts: its busy loops are processes it stops, and it refuses bad options."""

from __future__ import annotations

import os
import subprocess
import sys

from simulators.bench.realtime import busy_loops
from tests.sims import ROOT


def _running(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def test_busy_loops_run_beside_the_bench_and_are_stopped_by_their_pids() -> None:
    with busy_loops(2) as pids:
        assert len(pids) == 2 and all(_running(pid) for pid in pids) and os.getpid() not in pids
    assert not any(_running(pid) for pid in pids)


def test_busy_loops_are_stopped_when_the_run_fails() -> None:
    try:
        with busy_loops(1) as pids:
            raise RuntimeError("the run failed")
    except RuntimeError:
        pass
    assert not _running(pids[0])


def test_bench_realtime_refuses_a_negative_count_of_busy_cores() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "cell.cli", "bench", "realtime", "--busy-cores", "-1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and "--busy-cores must be 0 or more" in result.stderr
