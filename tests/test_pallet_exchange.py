"""The line's pallet exchanges seen at any moment of the cycle, on the digital twin with the daemon: a pallet
exchanged while the tool is out of the pallet zone ends the old pallet (abandoned, with what was delivered
from it) and the cell starts the new one at its next entry; a pallet pulled out under the tool stops the arm
and holds the cell with an alarm of its own (63)."""

from __future__ import annotations

import pytest

from tests.sims import ON_THE_TWIN, run_privately

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def outcome() -> dict:
    return run_privately("tests.pallet_checks", "outcome", timeout_s=900)["outcome"]


def test_a_pallet_exchanged_at_any_phase_is_ridden_out_and_one_pulled_under_the_tool_holds_with_alarm_63(
    outcome,
) -> None:
    seen = [
        (i["fault"], i["phase"], i["seen_phase"], i["state"], i["alarm"], i["recovered"]) for i in outcome["injections"]
    ]
    assert seen == [
        ("pallet_exchanged", "transfer", "transfer", "EXECUTE", 0, True),
        ("pallet_exchanged", "place", "place", "EXECUTE", 0, True),
        ("pallet_pulled", "recentering", "recentering", "HELD", 63, True),
        ("pallet_pulled", "approach", "approach", "HELD", 63, True),
        ("pallet_pulled", "grip", "grip", "HELD", 63, True),
    ]


def test_each_pallet_the_line_took_away_ends_abandoned_with_what_was_delivered_from_it(outcome) -> None:
    pallets = outcome["journal_pallets"]
    # Each pallet the line brought after one was pulled is a new pallet in the journal: the cell waited for it.
    # An exchange the line makes while the cell is away at the conveyor may be followed by the next before
    # the cell is back (a slow machine): the cell then sees only the later pallet, as a cell on a line would.
    seqs = [p["plc_seq"] for p in pallets]
    assert seqs[0] == 1 and seqs[-1] == 6 and seqs == sorted(set(seqs)) and len(seqs) >= 5
    assert [p["status"] for p in pallets] == ["abandoned"] * (len(pallets) - 1) + ["complete"]
    assert all(p["delivered"] is not None and p["wickets_left"] is not None for p in pallets)
    assert sum(p["delivered"] for p in pallets) == outcome["journal_delivered"] == outcome["deliveries"]


def test_after_the_exchanges_nothing_was_picked_twice_or_touched_and_the_last_pallet_completed(outcome) -> None:
    assert outcome["end_state"] == "COMPLETE"
    assert outcome["sound"], outcome["problems"]
