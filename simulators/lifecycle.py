"""How every simulator runs: it says `ready` on one line once it serves, then waits for SIGTERM or Ctrl-C;
and the scheduling priority a device simulator asks for."""

from __future__ import annotations

import os
import signal
import threading

# A real controller, PLC and camera have hardware of their own: on the one machine of the twin, the
# device simulators are scheduled before the cell, its vision and whatever else the machine runs
# (niceness is -20 to 19, lower first). The UR controller's 2 ms cycle comes first of all.
UR_NICENESS, DEVICES_NICENESS = -10, -5


def ask_priority(niceness: int) -> int:
    """Run this process at `niceness` where the system lets it (root, or CAP_SYS_NICE); its niceness now."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, niceness)
    except PermissionError:
        pass  # an unprivileged user: it runs as started, and the renderer below it
    return os.getpriority(os.PRIO_PROCESS, 0)


def serve_until_terminated(ready_line: str) -> None:
    """Print the ready line (it must contain 'ready') and block until SIGTERM or SIGINT."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(ready_line, flush=True)
    stop.wait()
