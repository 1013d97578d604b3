"""Run a `wicket-cell sim ...` simulator as a child process, for tests and benchmarks.

Every simulator prints one line containing `ready` once it serves and exits with 0 on SIGTERM.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from simulators.ur.control import URControl


@contextmanager
def simulator(*args: str) -> Iterator[subprocess.Popen]:
    """Start `wicket-cell sim ARGS`, wait for its `ready` line; stop it by its PID, and check its exit."""
    process = subprocess.Popen([sys.executable, "-m", "cell.cli", "sim", *args],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None and process.stderr is not None
        line = process.stdout.readline()
        if "ready" not in line:
            process.wait(timeout=10)
            raise RuntimeError(f"sim {' '.join(args)} did not start: {line.strip()} {process.stderr.read().strip()}")
        yield process
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5)
    if process.returncode != 0:
        raise RuntimeError(f"sim {' '.join(args)} exited with {process.returncode}: {process.stderr.read().strip()}")


@contextmanager
def ur_simulator(host: str, *args: str, speedup: float = 1.0) -> Iterator[URControl]:
    """The UR simulator on `host`, and its control client."""
    with simulator("ur", "--host", host, "--speedup", str(speedup), *args):
        control = URControl(host)
        try:
            yield control
        finally:
            control.close()
