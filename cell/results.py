"""What a pick came to: its outcome (delivered, skipped with a reason, failed with the error) and its
figures, for the journal, the PLC, the status page and the reports."""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

SAME_WICKET_MM = 40.0  # markers closer than this in the pallet frame are one wicket seen twice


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

    @classmethod
    def parse(cls, text: str) -> Outcome:
        """The outcome as the journal wrote it."""
        kind, _, reason = text.partition(": ")
        return cls(OutcomeKind(kind), reason)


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
    last_shot: str | None = None  # the name of the last capture that looked at this wicket (its close-up)
    planned_error_mm: list[float] | None = None  # finger 1's planned offset to its pin, tool frame (2's: opposite)
    image: str | None = None  # a skipped wicket's last capture, saved in the images folder (its path there)
    pushes: int = 0  # leaning pins pushed upright before the grip (docs/straightening.md)
    release_spacing_mm: float | None = None  # where a pitch axis sets the held pins for the release (None: fixed)

    def as_record(self) -> dict[str, Any]:
        """JSON-ready, the outcome as the journal writes it."""
        return {**self.__dict__, "outcome": None if self.outcome is None else str(self.outcome)}


def last_per_wicket(results: Iterable[PickResult]) -> list[PickResult]:
    """Each wicket's last result, in the order they came (wickets told apart by their markers; a result
    without a marker stands alone)."""
    last: list[PickResult] = []
    for result in results:
        if result.marker_mm is not None:
            marker = np.asarray(result.marker_mm, dtype=float)
            last = [
                r
                for r in last
                if r.marker_mm is None or np.linalg.norm(np.asarray(r.marker_mm) - marker) >= SAME_WICKET_MM
            ]
        last.append(result)
    return last


def left_behind(results: Iterable[PickResult]) -> list[PickResult]:
    """The wickets a pallet's results leave on it: each wicket's last result, where that was a skip. A
    failed try is tried again, and a skipped wicket taken later is gone."""
    return [r for r in last_per_wicket(results) if r.outcome is not None and r.outcome.kind == OutcomeKind.SKIPPED]


def delivered_on(results: Iterable[PickResult]) -> int:
    """How many wickets a pallet's results took off it."""
    return sum(result.outcome == DELIVERED for result in results)
