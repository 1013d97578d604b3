"""A simulator's event log: what it did and when, the newest few hundred lines, for its control socket."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable


class EventLog:
    def __init__(self, clock: Callable[[], float], keep: int = 500) -> None:
        self.clock = clock
        self._lines: deque[str] = deque(maxlen=keep)

    def add(self, event: str) -> None:
        self._lines.append(f"{self.clock():.3f} {event}")

    def recent(self, count: int = 50) -> list[str]:
        return list(self._lines)[-count:]
