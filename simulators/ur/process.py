"""Run `wicket-cell sim ur` as a child process: for tests and benchmarks that need a controller."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from simulators.ur.control import URControl


@contextmanager
def ur_simulator(host: str, *args: str, speedup: float = 1.0) -> Iterator[URControl]:
    """Start the simulator on `host`, wait for its `ready` line, yield its control client.

    It is stopped by its PID with SIGTERM (killed if it does not exit), and a non-zero exit is an error.
    """
    process = subprocess.Popen([sys.executable, "-m", "cell.cli", "sim", "ur", "--host", host, "--speedup", str(speedup), *args],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert process.stdout is not None and process.stderr is not None
        line = process.stdout.readline()
        if "ready" not in line:
            process.wait(timeout=10)
            raise RuntimeError(f"the UR simulator did not start on {host}: {line.strip()} {process.stderr.read().strip()}")
        control = URControl(host)
        try:
            yield control
        finally:
            control.close()
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5)
    if process.returncode != 0:
        raise RuntimeError(f"the UR simulator on {host} exited with {process.returncode}: {process.stderr.read().strip()}")
