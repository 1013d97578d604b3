"""What a pallet's results leave on it, and which skipped wickets the next pass looks at again."""

from __future__ import annotations

import numpy as np

from cell.overview import NEIGHBOUR_MM, PIN_NOT_FOUND, Settled
from cell.results import DELIVERED, Outcome, PickResult, failed, left_behind, skipped


def _result(outcome: Outcome, x_mm: float, y_mm: float = 200.0) -> PickResult:
    return PickResult("s2-small", outcome, 3, marker_mm=[x_mm, y_mm, 80.0])


def test_a_wickets_last_result_decides_whether_it_is_left() -> None:
    results = [
        _result(skipped("the tool would touch a pallet wall"), 100.0),
        _result(failed("gripper: one-pin grip"), 400.0),
        _result(skipped(f"{PIN_NOT_FOUND} at the second distance"), 700.0),
        _result(skipped("no gripper pose takes both pins"), 400.0 + 5.0),  # the failed one, tried again
        _result(DELIVERED, 700.0 - 10.0),  # seen again once a neighbour went, and taken
        _result(DELIVERED, 1000.0),
    ]
    left = left_behind(results)
    assert [r.outcome.reason for r in left if r.outcome] == [
        "the tool would touch a pallet wall",
        "no gripper pose takes both pins",
    ]


def test_a_skip_for_a_pin_not_seen_is_looked_at_again_once_a_neighbour_is_taken_off() -> None:
    settled = Settled()
    hidden, walled = np.array([300.0, 200.0, 80.0]), np.array([350.0, 500.0, 80.0])
    settled.skipped(hidden, f"{PIN_NOT_FOUND} at the second distance")
    settled.skipped(walled, "the tool would touch a pallet wall")
    assert settled.delivered(np.array([300.0 + NEIGHBOUR_MM + 1.0, 200.0, 80.0])) == 0  # too far to have hidden it
    assert len(settled.markers_mm) == 2
    assert settled.delivered(np.array([700.0, 250.0, 80.0])) == 1
    assert [m.tolist() for m in settled.markers_mm] == [walled.tolist()]  # a wall stays where it is
    assert settled.delivered(np.array([650.0, 250.0, 80.0])) == 0  # freed once; skipped again, it waits again


def test_an_outcome_reads_back_as_the_journal_wrote_it() -> None:
    for outcome in (DELIVERED, skipped("a pin was not found: in the overview: cut off"), failed("gripper: x")):
        assert Outcome.parse(str(outcome)) == outcome
