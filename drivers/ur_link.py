"""The ur-rtde client, run in a child process of its own that the UR driver supervises.

Why a process: ur-rtde 1.6's background threads crash or abort their process when the controller's
connection drops (its own reconnect runs from the receive thread), and its constructors hold the
GIL for as long as they wait. Here a lost connection ends only this child; the driver sees the pipe
close and starts a fresh one. The child exits as soon as ur-rtde reports the connection lost, even in
the middle of a call (ur-rtde retries inside it for seconds), rather than trusting its
half-reconnected state.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from multiprocessing.connection import Connection
from typing import Any

HEALTH_PERIOD_S = 0.05
LOSS_GRACE_S = 0.3  # after a failed call: time for ur-rtde to notice that the connection dropped with it


def _status(receive: Any, control: Any) -> dict[str, Any]:
    """Everything a waiting driver polls, in one round trip."""
    return {
        "progress": control.getAsyncOperationProgress(),
        "safety_mode": receive.getSafetyMode(),
        "robot_mode": receive.getRobotMode(),
        "runtime_state": receive.getRuntimeState(),
        "timestamp": receive.getTimestamp(),
        "q": receive.getActualQ(),
        "pose": receive.getActualTCPPose(),
        "inputs": receive.getActualDigitalInputBits(),
        "outputs": receive.getActualDigitalOutputBits(),
    }


def serve(connection: Connection, host: str) -> None:
    """Connect the four ur-rtde interfaces, then run the parent's calls until told to close."""
    import dashboard_client
    import rtde_control
    import rtde_io
    import rtde_receive

    try:
        dashboard = dashboard_client.DashboardClient(host)
        dashboard.connect()
        receive = rtde_receive.RTDEReceiveInterface(host)
        control = rtde_control.RTDEControlInterface(host)
        io = rtde_io.RTDEIOInterface(host)
    except Exception as error:  # ur-rtde raises RuntimeError and others for a refused or silent controller
        connection.send(("error", type(error).__name__, str(error)))
        os._exit(0)
    connection.send(("ok", None))
    targets = {"receive": receive, "control": control, "io": io, "dashboard": dashboard}
    closing = threading.Event()
    threading.Thread(target=_end_when_disconnected, args=(receive, control, closing), daemon=True).start()
    while True:
        if not connection.poll(HEALTH_PERIOD_S):
            continue
        try:
            request = connection.recv()
        except (EOFError, OSError):
            os._exit(0)  # the parent is gone: stop kicking the watchdog, so the arm stops
        target, method, args = request
        if target == "close":
            closing.set()
            for interface in (control, io, receive):
                interface.disconnect()
            dashboard.disconnect()
            connection.send(("ok", None))
            os._exit(0)
        try:
            value = _status(receive, control) if target == "status" else getattr(targets[target], method)(*args)
            reply: tuple = ("ok", value)
        except Exception as error:  # every ur-rtde failure goes back to the parent, which classifies it
            reply = ("error" if _still_connected(receive, control) else "lost", type(error).__name__, str(error))
        connection.send(reply)


def _end_when_disconnected(receive: Any, control: Any, closing: threading.Event) -> None:
    """On a thread of its own: end the process as soon as ur-rtde reports the connection lost, even while
    a call is under way (ur-rtde retries inside it, for seconds). The pipe closing tells the parent;
    destructors would abort on the dead sockets."""
    while receive.isConnected() and control.isConnected():
        if closing.wait(HEALTH_PERIOD_S):
            return
    if not closing.is_set():
        os._exit(3)


def _still_connected(receive: Any, control: Any) -> bool:
    """Whether the link is still up after a call failed: ur-rtde's threads see a dropped connection a
    few cycles after the call that failed with it, so the answer waits LOSS_GRACE_S for them."""
    deadline = time.monotonic() + LOSS_GRACE_S
    while receive.isConnected() and control.isConnected():
        if time.monotonic() > deadline:
            return True
        time.sleep(0.01)
    return False


if __name__ == "__main__":
    serve(Connection(int(sys.argv[2])), sys.argv[1])
