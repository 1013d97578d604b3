"""The cell's journal: one SQLite file with every pallet, wicket found, capture, pick, state change
and alarm, each written (and on disk) before the cell acts on it.

WAL mode with synchronous=FULL: a record is durable once its call returns, so a kill -9 or a power
cut at any moment loses nothing that was written, and a half-written transaction is rolled back
on the next open. A pick is written twice: when it starts (the intent) and when it ends, so a
restart finds the pick that was under way and the pallet it belongs to.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS pallets (
    id INTEGER PRIMARY KEY, plc_seq INTEGER NOT NULL, started_s REAL NOT NULL, ended_s REAL, status TEXT);
CREATE TABLE IF NOT EXISTS wickets (
    id INTEGER PRIMARY KEY, pallet_id INTEGER NOT NULL REFERENCES pallets(id), recipe TEXT NOT NULL,
    marker_mm TEXT NOT NULL, found_s REAL NOT NULL);
CREATE TABLE IF NOT EXISTS captures (
    id INTEGER PRIMARY KEY, pallet_id INTEGER REFERENCES pallets(id), wicket_id INTEGER REFERENCES wickets(id),
    name TEXT NOT NULL, pose TEXT NOT NULL, settings TEXT NOT NULL, result TEXT NOT NULL, image TEXT, taken_s REAL NOT NULL);
CREATE TABLE IF NOT EXISTS picks (
    id INTEGER PRIMARY KEY, pallet_id INTEGER NOT NULL REFERENCES pallets(id), wicket_id INTEGER NOT NULL REFERENCES wickets(id),
    started_s REAL NOT NULL, ended_s REAL, outcome TEXT, cycle_s REAL, captures INTEGER, grip_mm TEXT, error TEXT);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY, at_s REAL NOT NULL, kind TEXT NOT NULL, state TEXT, mode TEXT, alarm INTEGER, detail TEXT);
CREATE INDEX IF NOT EXISTS picks_by_pallet ON picks(pallet_id);
CREATE INDEX IF NOT EXISTS events_by_time ON events(at_s);
"""


@dataclass(frozen=True)
class OpenPallet:
    """A pallet the journal has not seen ended: what a restart resumes."""

    id: int
    plc_seq: int
    settled_markers_mm: list[list[float]]  # wickets delivered or skipped: not to be picked again
    pick_under_way: dict[str, Any] | None  # a pick started and not ended: the wicket may be in the gripper


class Journal:
    """Durable records of the cell's work; safe to call from the cell's threads (one connection, one lock)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(self.path), check_same_thread=False, isolation_level=None)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.executescript(SCHEMA)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def _insert(self, table: str, **values: Any) -> int:
        names = ", ".join(values)
        marks = ", ".join("?" for _ in values)
        with self._write() as db:
            return int(db.execute(f"INSERT INTO {table} ({names}) VALUES ({marks})", tuple(values.values())).lastrowid)

    # ------------------------------------------------------------------ records
    def pallet_started(self, plc_seq: int) -> int:
        return self._insert("pallets", plc_seq=plc_seq, started_s=time.time())

    def pallet_ended(self, pallet_id: int, status: str) -> None:
        with self._write() as db:
            db.execute("UPDATE pallets SET ended_s = ?, status = ? WHERE id = ?", (time.time(), status, pallet_id))

    def wicket_found(self, pallet_id: int, recipe: str, marker_mm: Sequence[float]) -> int:
        return self._insert("wickets", pallet_id=pallet_id, recipe=recipe, marker_mm=json.dumps([float(v) for v in marker_mm]),
                            found_s=time.time())

    def capture(self, pallet_id: int | None, name: str, T_pallet_camera: Any, settings: dict[str, Any], result: str,
                wicket_id: int | None = None, image: str | None = None) -> int:
        return self._insert("captures", pallet_id=pallet_id, wicket_id=wicket_id, name=name,
                            pose=json.dumps([[float(v) for v in row] for row in T_pallet_camera]),
                            settings=json.dumps(settings), result=result, image=image, taken_s=time.time())

    def pick_started(self, pallet_id: int, wicket_id: int) -> int:
        """Written before the arm moves for this wicket."""
        return self._insert("picks", pallet_id=pallet_id, wicket_id=wicket_id, started_s=time.time())

    def pick_ended(self, pick_id: int, outcome: str, cycle_s: float | None, captures: int,
                   grip_mm: Sequence[float] | None = None, error: str | None = None) -> None:
        with self._write() as db:
            db.execute("UPDATE picks SET ended_s = ?, outcome = ?, cycle_s = ?, captures = ?, grip_mm = ?, error = ? WHERE id = ?",
                       (time.time(), outcome, cycle_s, captures, None if grip_mm is None else json.dumps(list(grip_mm)), error,
                        pick_id))

    def event(self, kind: str, state: str | None = None, mode: str | None = None, alarm: int | None = None,
              detail: str | None = None) -> int:
        """A state change, a mode change, an alarm or a command, as it happens."""
        return self._insert("events", at_s=time.time(), kind=kind, state=state, mode=mode, alarm=alarm, detail=detail)

    # ------------------------------------------------------------------ reading
    def open_pallet(self) -> OpenPallet | None:
        """The newest pallet not ended, with what a restart needs to resume it; None if every pallet ended."""
        with self._lock:
            row = self._db.execute("SELECT id, plc_seq FROM pallets WHERE ended_s IS NULL ORDER BY id DESC LIMIT 1").fetchone()
            if row is None:
                return None
            settled = [json.loads(r["marker_mm"]) for r in self._db.execute(
                "SELECT w.marker_mm FROM picks p JOIN wickets w ON w.id = p.wicket_id WHERE p.pallet_id = ? AND p.ended_s IS NOT NULL",
                (row["id"],))]
            under_way = self._db.execute(
                "SELECT p.id, p.wicket_id, w.recipe, w.marker_mm FROM picks p JOIN wickets w ON w.id = p.wicket_id "
                "WHERE p.pallet_id = ? AND p.ended_s IS NULL ORDER BY p.id DESC LIMIT 1", (row["id"],)).fetchone()
        return OpenPallet(int(row["id"]), int(row["plc_seq"]), settled, None if under_way is None else dict(under_way))

    def rows(self, table: str, **equal: Any) -> list[dict[str, Any]]:
        """Every row of a table (pallets, wickets, captures, picks, events), filtered on equal columns."""
        if table not in ("pallets", "wickets", "captures", "picks", "events"):
            raise KeyError(f"no table {table!r}; expected pallets, wickets, captures, picks or events")
        if not all(column.isidentifier() for column in equal):
            raise KeyError(f"filter columns must be plain names, got {sorted(equal)}")
        where = " AND ".join(f"{column} = ?" for column in equal)
        query = f"SELECT * FROM {table}" + (f" WHERE {where}" if where else "") + " ORDER BY id"
        with self._lock:
            return [dict(r) for r in self._db.execute(query, tuple(equal.values()))]

    def integrity(self) -> str:
        with self._lock:
            return str(self._db.execute("PRAGMA integrity_check").fetchone()[0])
