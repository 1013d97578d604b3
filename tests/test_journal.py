"""The journal: records round-trip, a restart finds the pallet and the pick under way, and a kill -9
of the writing process loses no record it had written."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from typing import Any

import numpy as np
import pytest

from cell.alarms import JournalError
from cell.journal import SCHEMA, Journal
from tests.sims import ROOT, run_privately

WRITER = """
import sys
from cell.journal import Journal
from cell.alarms import JournalError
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
    injected: dict[str, Any] = {"outcome = 1 or 1": 1}
    with pytest.raises(KeyError, match="plain names"):
        journal.rows("picks", **injected)


def test_a_restart_finds_how_far_the_pick_got_and_a_failed_try_is_not_settled(tmp_path) -> None:
    journal = Journal(tmp_path / "journal.sqlite")
    pallet = journal.pallet_started(plc_seq=3)
    failed = journal.pick_started(pallet, journal.wicket_found(pallet, "s2-small", [100.0, 100.0, 80.0]))
    journal.pick_ended(failed, "failed: protective stop", None, 2)
    skipped = journal.pick_started(pallet, journal.wicket_found(pallet, "s2-small", [300.0, 100.0, 80.0]))
    journal.pick_ended(skipped, "skipped: a pin was not found", None, 3)
    carried = journal.pick_started(pallet, journal.wicket_found(pallet, "s6-xlarge", [500.0, 100.0, 80.0]))
    journal.pick_phase(carried, "gripping", [501.0, 99.0, 60.0], turned=True)
    journal.close()

    open_pallet = Journal(tmp_path / "journal.sqlite").open_pallet()
    assert open_pallet is not None and open_pallet.settled_markers_mm == [
        [300.0, 100.0, 80.0]
    ]  # the failed try is tried again
    under_way = open_pallet.pick_under_way
    assert under_way is not None
    assert (under_way["id"], under_way["recipe"], under_way["phase"], under_way["turned"]) == (
        carried,
        "s6-xlarge",
        "gripping",
        1,
    )
    assert under_way["grip_mm"] == [501.0, 99.0, 60.0] and under_way["marker_mm"] == [500.0, 100.0, 80.0]
    with pytest.raises(ValueError, match="no pick phase 'lifting'"):
        Journal(tmp_path / "journal.sqlite").pick_phase(carried, "lifting")
    again = Journal(tmp_path / "journal.sqlite")
    assert under_way["release_mm"] is None  # not planned before the grip is verified
    again.pick_phase(carried, "carrying", release_mm=183.5)  # where the pitch axis sets the held pins to hang them
    again.pick_phase(carried, "placing", placed_seq=41)  # the PLC's placed_seq before the release
    under_way = again.open_pallet().pick_under_way
    assert (under_way["phase"], under_way["placed_seq"], under_way["grip_mm"], under_way["release_mm"]) == (
        "placing",
        41,
        [501.0, 99.0, 60.0],
        183.5,
    )


def test_a_journal_from_before_a_column_was_added_gets_it(tmp_path) -> None:
    path = tmp_path / "journal.sqlite"
    old = sqlite3.connect(path)
    old.executescript(SCHEMA.replace(", placed_seq INTEGER", ""))
    old.close()
    journal = Journal(path)
    pallet = journal.pallet_started(plc_seq=1)
    pick = journal.pick_started(pallet, journal.wicket_found(pallet, "s2-small", [1.0, 2.0, 3.0]))
    journal.pick_phase(pick, "placing", placed_seq=5)
    assert journal.rows("picks")[0]["placed_seq"] == 5


def _pallet_with_captures(journal: Journal, seq: int, captures: int, ended: bool = True) -> int:
    pallet = journal.pallet_started(plc_seq=seq)
    wicket = journal.wicket_found(pallet, "s2-small", [1.0, 2.0, 3.0])
    for n in range(captures):
        journal.capture(pallet, f"wicket-pinA-{n}", np.eye(4), {"exposure_us": 10000}, "x" * 2000, wicket_id=wicket)
    journal.pick_ended(journal.pick_started(pallet, wicket), "delivered", 8.0, captures)
    if ended:
        journal.pallet_ended(pallet, "complete")
    return pallet


def test_retention_deletes_the_oldest_ended_pallets_to_the_cap_and_never_the_open_one(tmp_path) -> None:
    journal = Journal(tmp_path / "journal.sqlite")
    pallets = [_pallet_with_captures(journal, seq, 100) for seq in range(1, 6)]
    open_one = _pallet_with_captures(journal, 6, 100, ended=False)
    journal.event("state", state="EXECUTE")
    assert journal.prune(max_age_s=1e9, max_bytes=10**9) == 0  # within both caps: nothing goes
    before = journal.size_bytes()  # the log checkpointed into the file by the prune

    deleted = journal.prune(max_age_s=1e9, max_bytes=before // 3)
    kept = [p["id"] for p in journal.rows("pallets")]
    assert deleted >= 3 and kept == pallets[deleted:] + [open_one]  # oldest first, the open pallet stays
    assert journal.size_bytes() < before // 2  # the pages went back to the file system
    assert {c["pallet_id"] for c in journal.rows("captures")} == set(kept)
    assert {p["pallet_id"] for p in journal.rows("picks")} == set(kept)
    assert journal.integrity() == "ok"

    assert journal.prune(max_age_s=0.0, max_bytes=10**9) == len(kept) - 1  # every ended pallet is older than no time
    assert [p["id"] for p in journal.rows("pallets")] == [open_one]
    assert journal.rows("events") == []


def test_a_full_disk_is_a_journal_error_and_the_records_before_it_stay(tmp_path) -> None:
    journal = Journal(tmp_path / "journal.sqlite")
    kept = journal.event("state", state="EXECUTE")
    journal._db.execute(
        f"PRAGMA max_page_count = {journal._db.execute('PRAGMA page_count').fetchone()[0]}"
    )  # SQLITE_FULL from here
    with pytest.raises(JournalError, match="cannot be written: database or disk is full"):
        for n in range(1000):
            journal.capture(None, f"overview-{n}", np.eye(4), {}, "y" * 4000)
    journal.close()
    reopened = Journal(tmp_path / "journal.sqlite")
    assert reopened.integrity() == "ok" and [e["id"] for e in reopened.rows("events")] == [kept]


def test_queries_filter_on_time_prefix_and_count_and_a_reader_opens_read_only(tmp_path) -> None:
    path = tmp_path / "journal.sqlite"
    journal = Journal(path)
    pallet = journal.pallet_started(plc_seq=1)
    outcomes = ["delivered", "skipped: a pin was not found", "failed: camera timeout", "delivered"]
    for outcome in outcomes:
        journal.pick_ended(
            journal.pick_started(pallet, journal.wicket_found(pallet, "s2-small", [0.0, 0.0, 0.0])), outcome, None, 1
        )
    reader = Journal(path, readonly=True)
    assert [p["outcome"] for p in reader.rows("picks", starting={"outcome": "delivered"})] == ["delivered", "delivered"]
    assert [p["outcome"] for p in reader.rows("picks", limit=2)] == outcomes[2:]  # the newest two, in the order written
    assert reader.rows("picks", since_s=time.time() + 60) == []
    with pytest.raises(JournalError, match="no such file"):
        Journal(tmp_path / "missing.sqlite", readonly=True)
    with pytest.raises(JournalError, match="cannot be written"):
        reader.event("state")


def test_records_the_full_disk_refused_are_written_once_it_takes_them_again(tmp_path) -> None:
    journal = Journal(tmp_path / "journal.sqlite")
    pallet = journal.pallet_started(plc_seq=1)
    pick = journal.pick_started(pallet, journal.wicket_found(pallet, "s2-small", [0.0, 0.0, 0.0]))
    pages = journal._db.execute("PRAGMA page_count").fetchone()[0]
    journal._db.execute(f"PRAGMA max_page_count = {pages}")
    with pytest.raises(JournalError):
        for _ in range(1000):  # fill the last page
            journal.event("state", detail="y" * 4000)
    refused = journal.unwritten
    with pytest.raises(JournalError):
        journal.pick_ended(pick, "delivered", 8.1, 2)  # the wicket is on the conveyor: this must not be lost
    assert journal.unwritten == refused + 1
    journal._db.execute(f"PRAGMA max_page_count = {pages + 1000}")  # space again
    journal.event("state", state="EXECUTE")
    assert journal.unwritten == 0
    (ended,) = journal.rows("picks")
    assert (ended["outcome"], ended["cycle_s"]) == ("delivered", 8.1)
    assert [e["state"] for e in journal.rows("events")][-1] == "EXECUTE"


def test_on_a_full_disk_the_reserve_keeps_the_work_done_through_a_kill_and_new_work_waits_for_space() -> None:
    seen = run_privately("tests.journal_checks", "reserve", timeout_s=120)["reserve"]
    before, after, freed = seen["before_kill"], seen["after_kill"], seen["freed"]
    assert before["reserve_made"] >= 256 * 1024
    assert (
        before["new_work_on_the_full_disk"]["raised"] == "JournalError"
    )  # refused, and the reserve kept for work done
    assert before["pick_end"] == {"raised": "DiskFull", "written": True}  # the cell holds, the record is on disk
    assert before["hold"] == {"raised": "DiskFull", "written": True}
    assert before["new_work_on_the_reserve"] == {"raised": "DiskFull", "written": False}
    assert (before["reserve_left"], before["unwritten"]) == (False, 0)
    assert after["exit"] == -9 and after["integrity"] == "ok"
    assert after["picks"] == [["delivered", 8.2, 7]]  # killed on a full disk, and nothing of it lost
    assert after["events"][-1] == ["HELD", 70]
    assert after["on_reserve_at_open"]  # still full: no room to make the reserve again
    assert freed["new_pick"] > 0 and not freed["on_reserve"] and freed["reserve_bytes"] >= 256 * 1024
