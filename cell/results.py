"""What a pick came to: its outcome (delivered, skipped with a reason, failed with the error) and its
figures, for the journal, the PLC, the status page and the reports."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any


class OutcomeKind(StrEnum):
    DELIVERED = "delivered"  # hung on the conveyor
    SKIPPED = "skipped"  # left on the pallet, for a reason a person can read
    FAILED = "failed"  # the error that held or aborted the cell during this pick: tried again


@dataclass(frozen=True)
class Outcome:
    """How a pick ended; written as "delivered", "skipped: <reason>" or "failed: <error>" (the journal's)."""

    kind: OutcomeKind
    reason: str = ""

    def __str__(self) -> str:
        return f"{self.kind}: {self.reason}" if self.reason else str(self.kind)


DELIVERED = Outcome(OutcomeKind.DELIVERED)


def skipped(reason: object) -> Outcome:
    return Outcome(OutcomeKind.SKIPPED, str(reason))


def failed(reason: object) -> Outcome:
    return Outcome(OutcomeKind.FAILED, str(reason))


@dataclass
class PickResult:
    recipe: str
    outcome: Outcome | None  # None while the pick is under way
    captures: int
    grip_mm: list[float] | None = None
    marker_mm: list[float] | None = None  # where the wicket's marker was seen, pallet frame
    grip_attempts: int = 0
    started_s: float = field(default_factory=time.monotonic)  # monotonic clock, for the cycle-time account
    ended_s: float = 0.0
    vision_s: float = 0.0

    def as_record(self) -> dict[str, Any]:
        """JSON-ready, the outcome as the journal writes it."""
        return {**self.__dict__, "outcome": None if self.outcome is None else str(self.outcome)}
