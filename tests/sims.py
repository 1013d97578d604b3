"""Simulators for tests, in processes of their own, each on its own loopback address or port."""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from simulators.control import SimulatorControl
from simulators.process import simulator
from simulators.process import ur_simulator as start_simulator
from simulators.ur.control import URControl

ROOT = Path(__file__).resolve().parents[1]
_ADDRESSES = itertools.count()
_PORTS = itertools.count(15100 + os.getpid() % 200 * 20)


def next_address() -> str:
    """A loopback address that no other simulator of this test run serves on."""
    n = next(_ADDRESSES)
    return f"127.0.{1 + n // 250}.{n % 250 + 2}"


@contextmanager
def ur_simulator(*args: str, speedup: float = 10.0) -> Iterator[tuple[str, URControl]]:
    host = next_address()
    with start_simulator(host, *args, speedup=speedup) as control:
        yield host, control


@contextmanager
def plc_simulator(*args: str) -> Iterator[tuple[int, SimulatorControl]]:
    """The PLC simulator on 127.0.0.1 and ports of its own: (Modbus port, control client)."""
    port, control_port = next(_PORTS), next(_PORTS)
    with simulator("plc", "--host", "127.0.0.1", "--port", str(port), "--control-port", str(control_port), *args):
        control = SimulatorControl("127.0.0.1", control_port)
        try:
            yield port, control
        finally:
            control.close()


def wait_until(condition: Callable[[], bool], timeout_s: float = 5.0, what: str = "the condition") -> None:
    """Poll (bounded) until the condition holds: state crosses a stream before a client sees it."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.01)
