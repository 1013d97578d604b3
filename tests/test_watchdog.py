"""systemd's watchdog is fed on the state machine's progress, not on its thread being alive: a machine
deadlocked in an event stops the feeding (systemd then restarts the daemon), and one that takes events
again is fed again."""

from __future__ import annotations

import socket
import threading
from pathlib import Path

import pytest

from cell.daemon import feed_watchdog
from cell.packml import Event, UnitController
from drivers.plc_interface import CommandResult
from simulators.process import wait_until

INTERVAL_S, TICK_S = 0.2, 0.05


class Mirror:
    """The unit's PLC side, kept in memory: this test is about the event thread, not the link."""

    def set_status(self, **changes: int) -> None:
        pass

    def acknowledge(self, command_seq: int, result: CommandResult) -> None:
        pass


def test_a_deadlocked_state_machine_stops_the_watchdog_and_one_that_moves_again_feeds_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    systemd = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    systemd.bind(str(tmp_path / "notify"))
    systemd.settimeout(0.05)
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify"))
    heard: list[str] = []

    def hear() -> None:
        while not stopping.is_set():
            try:
                heard.extend(systemd.recv(4096).decode().splitlines())
            except TimeoutError:
                continue

    released, deadlocked = threading.Event(), threading.Event()

    def stuck(present: bool, seq: int) -> None:  # a callback that waits on what never comes while deadlocked
        deadlocked.set()
        released.wait(60)

    unit = UnitController(Mirror(), on_pallet=stuck)
    unit.launch()
    stopping = threading.Event()
    listener = threading.Thread(target=hear, daemon=True)
    feeder = threading.Thread(
        target=feed_watchdog, args=(unit, stopping, INTERVAL_S, lambda: (True, []), TICK_S), daemon=True
    )
    listener.start()
    feeder.start()
    try:
        wait_until(lambda: heard.count("WATCHDOG=1") >= 2, 30, "the watchdog fed")
        unit.post(Event("pallet", {"present": True, "seq": 2}))
        assert deadlocked.wait(30)
        fed_when_stuck = heard.count("WATCHDOG=1")  # at most one more: a ping taken before the deadlock
        stopping.wait(10 * INTERVAL_S)
        assert unit.running  # alive, and yet not fed: what a thread's liveness cannot tell
        assert heard.count("WATCHDOG=1") <= fed_when_stuck + 1
        released.set()
        wait_until(lambda: heard.count("WATCHDOG=1") >= fed_when_stuck + 3, 30, "the watchdog fed again")
    finally:
        released.set()
        stopping.set()
        feeder.join(timeout=5)
        listener.join(timeout=5)
        unit.close()
        systemd.close()
