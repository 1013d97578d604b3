"""`wicket-cell run` as a process beside the twin, for the daemon's tests and `bench faults`: started,
asked for its status over HTTP, stopped with SIGTERM or killed with SIGKILL, always by its PID.

Runs inside the twin's private network namespace; the daemon's HTTP status is on 127.0.0.1:8470
there, as config/cell-twin.yaml says.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

from simulators.harness.run import TWIN_CONFIG
from simulators.process import wait_until

STATUS_URL = "http://127.0.0.1:8470"


class CellService:
    def __init__(
        self, state_dir: Path, log: Path, config: Path = TWIN_CONFIG, env: dict[str, str] | None = None
    ) -> None:
        self.state_dir = state_dir
        self.log = log
        self.config = config
        self.env = env or {}
        self.process: subprocess.Popen | None = None

    def start(self, timeout_s: float = 60.0) -> None:
        """Start the daemon and wait until it answers for its status."""
        with self.log.open("a") as log:
            self.process = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "cell.cli",
                    "run",
                    "--config",
                    str(self.config),
                    "--state-dir",
                    str(self.state_dir),
                ],
                stdout=log,
                stderr=log,
                env={**os.environ, **self.env},
            )
        process = self.process
        wait_until(lambda: self.status() is not None or process.poll() is not None, timeout_s, "the daemon's status")
        if process.poll() is not None:
            raise RuntimeError(f"the daemon exited with {self.process.returncode}: {self.log.read_text()[-2000:]}")

    def get(self, path: str) -> tuple[int, bytes] | None:
        try:
            with urllib.request.urlopen(STATUS_URL + path, timeout=2.0) as answer:
                return answer.status, answer.read()
        except urllib.error.HTTPError as error:
            return error.code, error.read()
        except OSError:
            return None

    def status(self) -> dict[str, Any] | None:
        """/status as a strict JSON parser reads it (NaN and Infinity are not JSON: such a body is refused)."""
        answer = self.get("/status")
        return None if answer is None else json.loads(answer[1], parse_constant=_not_json)

    def wait_state(self, states: tuple[str, ...], timeout_s: float) -> dict[str, Any]:
        """The status once its state is one of these; a timeout says where the daemon was instead."""
        seen: dict[str, Any] = {}

        def reached() -> bool:
            nonlocal seen
            seen = self.status() or {}
            return seen.get("state") in states

        try:
            wait_until(reached, timeout_s, " or ".join(states), poll_s=0.1)
        except TimeoutError as error:
            where = f"state {seen['state']}, alarm {seen['alarm']}" if seen else "no status"
            raise TimeoutError(f"{error}; the daemon's last status: {where}") from None
        return seen

    def terminate(self, timeout_s: float = 60.0) -> int:
        """SIGTERM and wait: the daemon stops the cell safely and exits."""
        assert self.process is not None
        self.process.send_signal(signal.SIGTERM)
        return self.process.wait(timeout=timeout_s)

    def kill(self) -> None:
        """SIGKILL: nothing of the daemon's own runs after it."""
        assert self.process is not None
        os.kill(self.process.pid, signal.SIGKILL)
        self.process.wait(timeout=30)

    def close(self) -> None:
        """Whatever happened, no daemon is left running."""
        if self.process is not None and self.process.poll() is None:
            self.kill()


def _not_json(constant: str) -> Any:
    raise ValueError(f"/status sent {constant}, which is not JSON")
