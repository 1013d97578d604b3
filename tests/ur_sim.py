"""Simulators for tests, each on a loopback address of its own (the UR ports are fixed: 30004, ...)."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from simulators.ur.control import URControl
from simulators.ur.process import ur_simulator as start_simulator

ROOT = Path(__file__).resolve().parents[1]
_ADDRESSES = itertools.count()


def next_address() -> str:
    """A loopback address that no other simulator of this test run serves on."""
    n = next(_ADDRESSES)
    return f"127.0.{1 + n // 250}.{n % 250 + 2}"


@contextmanager
def ur_simulator(*args: str, speedup: float = 10.0) -> Iterator[tuple[str, URControl]]:
    host = next_address()
    with start_simulator(host, *args, speedup=speedup) as control:
        yield host, control


def wait_until(condition: Callable[[], bool], timeout_s: float = 5.0, what: str = "the condition") -> None:
    """Poll (bounded) until the condition holds: state crosses a stream before a client sees it."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.01)
