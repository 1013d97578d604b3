"""The journal: records round-trip, a restart finds the pallet and the pick under way, and a kill -9
of the writing process loses no record it had written."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cell.journal import Journal
from tests.sims import ROOT

WRITER = """
import sys
from cell.journal import Journal
journal = Journal(sys.argv[1])
for n in range(100_000):
    print(journal.event("state", state="EXECUTE", detail=str(n)), flush=True)
"""


def test_a_restart_finds_the_open_pallet_what_was_settled_and_the_pick_under_way(tmp_path) -> None:
    journal = Journal(tmp_path / "journal.sqlite")
    pallet = journal.pallet_started(plc_seq=7)
    first = journal.wicket_found(pallet, "s2-small", [100.0, 200.0, 80.0])
    second = journal.wicket_found(pallet, "s2-small", [400.0, 200.0, 80.0])
    journal.capture(pallet, "wicket-pinA-1", np.eye(4), {"exposure_us": 10000}, "pin found", wicket_id=first)
    done = journal.pick_started(pallet, first)
    journal.pick_ended(done, "delivered", 8.2, 2, [101.0, 201.0, 55.0])
    journal.pick_started(pallet, second)
    journal.close()

    reopened = Journal(tmp_path / "journal.sqlite")
    open_pallet = reopened.open_pallet()
    assert open_pallet is not None and (open_pallet.id, open_pallet.plc_seq) == (pallet, 7)
    assert open_pallet.settled_markers_mm == [[100.0, 200.0, 80.0]]
    assert open_pallet.pick_under_way is not None and open_pallet.pick_under_way["wicket_id"] == second
    (pick,) = reopened.rows("picks", outcome="delivered")
    assert (pick["cycle_s"], pick["captures"]) == (8.2, 2)
    assert reopened.rows("captures")[0]["result"] == "pin found"
    reopened.pallet_ended(pallet, "complete")
    assert reopened.open_pallet() is None


def test_a_kill_9_of_the_writer_loses_no_record_it_had_written(tmp_path) -> None:
    path = tmp_path / "journal.sqlite"
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    written: list[int] = []
    try:
        assert writer.stdout is not None
        deadline = time.monotonic() + 60.0
        while len(written) < 200 and time.monotonic() < deadline:
            written.append(int(writer.stdout.readline()))
    finally:
        os.kill(writer.pid, signal.SIGKILL)
        writer.wait(timeout=10)
    assert writer.returncode == -signal.SIGKILL and len(written) == 200
    journal = Journal(path)
    assert journal.integrity() == "ok"
    ids = {row["id"] for row in journal.rows("events")}
    assert set(written) <= ids  # every record acknowledged before the kill is there


def test_a_query_of_an_unknown_table_or_column_is_refused(tmp_path) -> None:
    journal = Journal(tmp_path / "journal.sqlite")
    with pytest.raises(KeyError, match="no table 'wickets; drop'"):
        journal.rows("wickets; drop")
    with pytest.raises(KeyError, match="plain names"):
        journal.rows("picks", **{"outcome = 1 or 1": 1})
