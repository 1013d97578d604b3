"""How every simulator runs: it says `ready` on one line once it serves, then waits for SIGTERM or Ctrl-C."""

from __future__ import annotations

import signal
import threading


def serve_until_terminated(ready_line: str) -> None:
    """Print the ready line (it must contain 'ready') and block until SIGTERM or SIGINT."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print(ready_line, flush=True)
    stop.wait()
