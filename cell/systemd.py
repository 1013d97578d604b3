"""systemd's service notification protocol (sd_notify), spoken directly: a datagram on the socket
systemd names in NOTIFY_SOCKET. Without that variable (not run by systemd) every call is a no-op."""

from __future__ import annotations

import os
import socket


def notify(*assignments: str) -> bool:
    """Send READY=1, WATCHDOG=1, STOPPING=1, STATUS=...; whether a supervisor was there to hear it."""
    address = os.environ.get("NOTIFY_SOCKET")
    if not address:
        return False
    if address.startswith("@"):  # an abstract socket
        address = "\0" + address[1:]
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect(address)
            sock.send(
                "\n".join(assignments).encode(), socket.MSG_DONTWAIT
            )  # a supervisor not reading must not stall the cell
        except OSError:
            return False
    return True


def watchdog_interval_s() -> float | None:
    """How often to send WATCHDOG=1: half of WatchdogSec (systemd passes WATCHDOG_USEC), or None."""
    usec, pid = os.environ.get("WATCHDOG_USEC"), os.environ.get("WATCHDOG_PID")
    if not usec or (pid and int(pid) != os.getpid()):
        return None
    return int(usec) / 1e6 / 2
