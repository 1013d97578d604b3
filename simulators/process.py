"""Run a `wicket-cell sim ...` simulator as a child process, for tests and benchmarks.

Every simulator prints one line containing `ready` once it serves and exits with 0 on SIGTERM.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from simulators.ur.control import URControl

TAIL_LINES = 40


@contextmanager
def simulator(*args: str) -> Iterator[subprocess.Popen]:
    """Start `wicket-cell sim ARGS`, wait for its `ready` line; stop it by its PID, and check its exit.

    Its output is drained all along (a full pipe would stall it), the last lines kept for the error."""
    process = subprocess.Popen(
        [sys.executable, "-m", "cell.cli", "sim", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    tail: deque[str] = deque(maxlen=TAIL_LINES)
    drains = []
    try:
        assert process.stdout is not None and process.stderr is not None
        line = process.stdout.readline()
        if "ready" not in line:
            process.wait(timeout=10)
            raise RuntimeError(f"sim {' '.join(args)} did not start: {line.strip()} {process.stderr.read().strip()}")
        drains = [
            threading.Thread(target=tail.extend, args=(stream,), daemon=True)
            for stream in (process.stdout, process.stderr)
        ]
        for drain in drains:
            drain.start()
        yield process
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5)
        for drain in drains:
            drain.join(timeout=5)
    if process.returncode != 0:
        raise RuntimeError(f"sim {' '.join(args)} exited with {process.returncode}: {''.join(tail).strip()}")


@contextmanager
def ur_simulator(host: str, *args: str, speedup: float = 1.0) -> Iterator[URControl]:
    """The UR simulator on `host`, and its control client."""
    with simulator("ur", "--host", host, "--speedup", str(speedup), *args):
        control = URControl(host)
        try:
            yield control
        finally:
            control.close()


POLL_MAX_S = 0.1  # a long wait polls no faster: each poll is a request the simulators answer on the same cores


def wait_until(
    condition: Callable[[], bool], timeout_s: float = 5.0, what: str = "the condition", poll_s: float = 0.01
) -> None:
    """Poll (bounded) until the condition holds: state crosses a stream before a client sees it.

    The pause starts at `poll_s` and doubles up to POLL_MAX_S: a short wait ends soon after its
    event, and a wait of minutes for a pallet does not take CPU from the twin it waits on."""
    deadline = time.monotonic() + timeout_s
    pause_s = poll_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what} ({timeout_s:g} s)")
        time.sleep(pause_s)
        pause_s = min(pause_s * 2, max(poll_s, POLL_MAX_S))
