"""Run `wicket-cell sim ur` in its own process for a test, on a loopback address of its own."""

from __future__ import annotations

import itertools
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from simulators.ur.control import SimulatorControl

ROOT = Path(__file__).resolve().parents[1]
_ADDRESSES = itertools.count()


def next_address() -> str:
    """A loopback address no other simulator of this run serves on (the ports are fixed: 30004, ...)."""
    n = next(_ADDRESSES)
    return f"127.0.{1 + n // 250}.{n % 250 + 2}"


@contextmanager
def ur_simulator(*args: str, speedup: float = 10.0) -> Iterator[tuple[str, SimulatorControl]]:
    """Start the simulator, wait for its `ready` line, yield (host, control); stop it by PID and check its exit."""
    host = next_address()
    process = subprocess.Popen([sys.executable, "-m", "cell.cli", "sim", "ur", "--host", host, "--speedup", str(speedup), *args],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None
        line = process.stdout.readline()
        assert "ready" in line, f"simulator did not start: {line!r} {process.stderr.read() if process.poll() is not None else ''}"
        control = SimulatorControl(host)
        yield host, control
        control.close()
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5)
    assert process.returncode == 0, process.stderr.read() if process.stderr else ""


def wait_until(condition: Callable[[], bool], timeout_s: float = 5.0, what: str = "the condition") -> None:
    """Poll (bounded) until the condition holds: state crosses a stream before a client sees it."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.01)
