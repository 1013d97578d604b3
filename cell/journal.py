"""The cell's journal: one SQLite file with every pallet, wicket found, capture, pick, state change
and alarm, each written (and on disk) before the cell acts on it.

WAL mode with synchronous=FULL: a record is durable once its call returns, so a kill -9 or a power
cut at any moment loses nothing that was written, and a half-written transaction is rolled back
on the next open. A pick is written when it starts (the intent), at each phase that changes what a
restart must do (`gripping`: the tool goes down to the pins, with the grip and its turn; `carrying`:
the grip is verified, the wicket leaves the pallet; `placing`: it is about to be released on the
conveyor), and when it ends, so a restart finds the pick that was under way, how far it got and the
pallet it belongs to.

A write that fails (the disk is full, the file cannot be written) raises JournalError: the cell
holds rather than act on what it cannot record. Against a full disk the journal keeps a reserve, a
file of zeros beside it: when the disk fills, the reserve is deleted and its room takes the records
of work already done (a pick's end, a capture, the hold and its alarm), so a crash while the disk is
full loses none of them; new work (a pallet, a wicket, a pick) is refused until space is freed and
the reserve is made again. Retention deletes whole ended pallets, oldest
first, with their rows, and gives the pages back to the file system (incremental vacuum), in short
transactions between the cell's writes.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

from cell.alarms import DiskFull, JournalError
from cell.results import Outcome, PickResult

SCHEMA = """
CREATE TABLE IF NOT EXISTS pallets (
    id INTEGER PRIMARY KEY, plc_seq INTEGER NOT NULL, started_s REAL NOT NULL, ended_s REAL, status TEXT);
CREATE TABLE IF NOT EXISTS wickets (
    id INTEGER PRIMARY KEY, pallet_id INTEGER NOT NULL REFERENCES pallets(id), recipe TEXT NOT NULL,
    marker_mm TEXT NOT NULL, found_s REAL NOT NULL);
CREATE TABLE IF NOT EXISTS captures (
    id INTEGER PRIMARY KEY, pallet_id INTEGER REFERENCES pallets(id), wicket_id INTEGER REFERENCES wickets(id),
    name TEXT NOT NULL, pose TEXT NOT NULL, settings TEXT NOT NULL, result TEXT NOT NULL, image TEXT,
    taken_s REAL NOT NULL);
CREATE TABLE IF NOT EXISTS picks (
    id INTEGER PRIMARY KEY, pallet_id INTEGER NOT NULL REFERENCES pallets(id),
    wicket_id INTEGER NOT NULL REFERENCES wickets(id),
    started_s REAL NOT NULL, ended_s REAL, outcome TEXT, cycle_s REAL, captures INTEGER, grip_mm TEXT, error TEXT,
    phase TEXT NOT NULL DEFAULT 'measuring', turned INTEGER, placed_seq INTEGER);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY, at_s REAL NOT NULL, kind TEXT NOT NULL, state TEXT, mode TEXT, alarm INTEGER, detail TEXT);
CREATE INDEX IF NOT EXISTS picks_by_pallet ON picks(pallet_id);
CREATE INDEX IF NOT EXISTS events_by_time ON events(at_s);
CREATE INDEX IF NOT EXISTS captures_by_pallet ON captures(pallet_id);
CREATE INDEX IF NOT EXISTS wickets_by_pallet ON wickets(pallet_id);
"""
ADDED_COLUMNS = (
    ("picks", "placed_seq", "INTEGER"),
    ("picks", "image", "TEXT"),  # a skipped wicket's last capture, as a PNG in the images folder
    ("pallets", "wickets_left", "INTEGER"),
    ("picks", "pushes", "INTEGER"),  # leaning pins pushed upright before the grip
    ("picks", "release_mm", "REAL"),  # where a pitch axis sets the held pins for the release
    ("pallets", "delivered", "INTEGER"),  # the wickets the cell took off it, however it ended
)  # (table, column, type) added to the schema since its first version


class PickPhase(StrEnum):
    """How far a pick got: what a restart finds it left at."""

    MEASURING = "measuring"  # from its start: nothing taken yet
    GRIPPING = "gripping"  # the tool goes down to the pins, with the grip and its turn
    CARRYING = "carrying"  # the grip is verified, the wicket leaves the pallet
    PLACING = "placing"  # about to be released on the conveyor


TIME_COLUMNS = {
    "pallets": "started_s",
    "wickets": "found_s",
    "captures": "taken_s",
    "picks": "started_s",
    "events": "at_s",
}
TABLES = tuple(TIME_COLUMNS)
RESERVE_SUFFIX = "-reserve"  # the reserve lies beside the journal: journal.sqlite-reserve


@dataclass(frozen=True)
class OpenPallet:
    """A pallet the journal has not seen ended: what a restart resumes."""

    id: int
    plc_seq: int
    settled_markers_mm: list[list[float]]  # wickets delivered or skipped: not to be picked again
    pick_under_way: (
        dict[str, Any] | None
    )  # a pick started and not ended (id, wicket_id, recipe, marker_mm, phase, grip_mm, turned, placed_seq, release_mm)


class Journal:
    """Durable records of the cell's work; safe to call from the cell's threads (one connection, one lock)."""

    def __init__(self, path: str | Path, readonly: bool = False, reserve_bytes: int = 0) -> None:
        """`readonly`: for a person's queries beside the running cell (WAL lets them read while it writes).
        `reserve_bytes`: the room kept for a full disk (0: none)."""
        self.path = Path(path)
        self._lock = threading.RLock()
        self._unwritten: list[tuple[str, tuple[Any, ...]]] = []
        self.reserve_bytes = reserve_bytes
        self._reserve = self.path.with_name(self.path.name + RESERVE_SUFFIX)
        self._on_reserve = False  # the reserve was given up to a full disk and is not made again yet
        if readonly:
            if not self.path.exists():
                raise JournalError(f"journal {self.path}: no such file")
            self._db = sqlite3.connect(
                f"file:{self.path}?mode=ro", uri=True, check_same_thread=False, isolation_level=None
            )
            self._db.row_factory = sqlite3.Row
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), check_same_thread=False, isolation_level=None)
            self._db.row_factory = sqlite3.Row
            self._db.execute(
                "PRAGMA auto_vacuum=INCREMENTAL"
            )  # takes effect in a new file: pruned pages can be given back
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.executescript(SCHEMA)
            for table, column, kind in ADDED_COLUMNS:  # a journal from before they were added
                if column not in {row["name"] for row in self._db.execute(f"PRAGMA table_info({table})")}:
                    self._db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
        except (sqlite3.Error, OSError) as error:
            raise JournalError(f"journal {self.path}: cannot be opened: {error}") from error
        self._on_reserve = not self._make_reserve()

    def close(self) -> None:
        with self._lock:
            self._db.close()

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One transaction, on disk when it returns; a failure to write is the cell's JournalError."""
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    yield self._db
                except BaseException:
                    if self._db.in_transaction:  # SQLite rolls a full disk's transaction back by itself
                        self._db.execute("ROLLBACK")
                    raise
                self._db.execute("COMMIT")
            except sqlite3.Error as error:
                raise JournalError(f"journal {self.path}: cannot be written: {error}") from error

    def _record(self, sql: str, values: Sequence[Any], keep: bool) -> int:
        """One statement in a transaction of its own, after those kept from failed writes (oldest first);
        the row id. `keep`: a record of work done, which no caller waits for the id of (an end, a phase,
        an event, a capture): on a full disk it is written on the reserve, or else kept in memory and
        written first by the next write that can. A record of new work is refused while on the reserve."""
        with self._lock:  # reentrant: _write takes it again
            if self._on_reserve:
                self._on_reserve = not self._make_reserve()
            if self._on_reserve and not keep:
                raise DiskFull(
                    f"journal {self.path}: the disk is full: no new work is recorded until space is freed "
                    f"(the journal's reserve holds the records of work done)",
                    written=False,
                )
            try:
                row = self._write_kept_and(sql, values)
            except JournalError as error:
                if not (keep and _disk_full(error) and self._give_up_reserve()):
                    if keep:
                        self._unwritten.append((sql, tuple(values)))
                    raise
                try:
                    row = self._write_kept_and(sql, values)
                except JournalError:
                    self._unwritten.append((sql, tuple(values)))
                    raise
            self._unwritten.clear()
            if self._on_reserve:
                raise DiskFull(
                    f"journal {self.path}: the disk is full: this record is written on the journal's reserve; "
                    f"free space for the cell to go on",
                    written=True,
                )
            return row

    def _write_kept_and(self, sql: str, values: Sequence[Any]) -> int:
        with self._write() as db:
            for kept_sql, kept_values in self._unwritten:
                db.execute(kept_sql, kept_values)
            return int(db.execute(sql, tuple(values)).lastrowid or 0)

    # ------------------------------------------------------------------ the reserve against a full disk
    def _make_reserve(self) -> bool:
        """The reserve in place, made when it is missing and the disk has room for it twice over; whether it is."""
        if self.reserve_bytes <= 0:
            return True
        try:
            if self._reserve.is_file() and self._reserve.stat().st_size >= self.reserve_bytes:
                return True
            room = os.statvfs(self._reserve.parent)
            if room.f_bavail * room.f_frsize < 2 * self.reserve_bytes:
                return False
            with open(self._reserve, "wb") as reserve:
                chunk = bytes(1 << 16)
                for _ in range(0, self.reserve_bytes, len(chunk)):
                    reserve.write(chunk)  # written, not sparse: its blocks are the room it keeps
                reserve.flush()
                os.fsync(reserve.fileno())
            return True
        except OSError:
            self._reserve.unlink(missing_ok=True)
            return False

    def _give_up_reserve(self) -> bool:
        """Delete the reserve for a full disk's records; False when there is none left to give."""
        if self.reserve_bytes <= 0 or not self._reserve.is_file():
            return False
        self._reserve.unlink()
        self._on_reserve = True
        return True

    @property
    def on_reserve(self) -> bool:
        """The disk filled and the journal writes on its reserve: new work is refused until space is freed."""
        return self._on_reserve

    def _insert(self, table: str, keep: bool = False, **values: Any) -> int:
        names = ", ".join(values)
        marks = ", ".join("?" for _ in values)
        return self._record(f"INSERT INTO {table} ({names}) VALUES ({marks})", tuple(values.values()), keep)

    @property
    def unwritten(self) -> int:
        """Records kept in memory because the disk would not take them (written with the next write that works)."""
        return len(self._unwritten)

    # ------------------------------------------------------------------ records
    def pallet_started(self, plc_seq: int) -> int:
        return self._insert("pallets", plc_seq=plc_seq, started_s=time.time())

    def pallet_ended(
        self, pallet_id: int, status: str, wickets_left: int | None = None, delivered: int | None = None
    ) -> None:
        """`status`: complete, rejected or abandoned (the line took it away before the cell ended it)."""
        self._record(
            "UPDATE pallets SET ended_s = ?, status = ?, wickets_left = ?, delivered = ? WHERE id = ?",
            (time.time(), status, wickets_left, delivered, pallet_id),
            keep=True,
        )

    def wicket_found(self, pallet_id: int, recipe: str, marker_mm: Sequence[float]) -> int:
        return self._insert(
            "wickets",
            pallet_id=pallet_id,
            recipe=recipe,
            marker_mm=json.dumps([float(v) for v in marker_mm]),
            found_s=time.time(),
        )

    def capture(
        self,
        pallet_id: int | None,
        name: str,
        T_pallet_camera: Any,
        settings: dict[str, Any],
        result: str,
        wicket_id: int | None = None,
        image: str | None = None,
    ) -> int:
        return self._insert(
            "captures",
            keep=True,
            pallet_id=pallet_id,
            wicket_id=wicket_id,
            name=name,
            pose=json.dumps([[float(v) for v in row] for row in T_pallet_camera]),
            settings=json.dumps(settings),
            result=result,
            image=image,
            taken_s=time.time(),
        )

    def pick_started(self, pallet_id: int, wicket_id: int) -> int:
        """Written before the arm moves for this wicket."""
        return self._insert("picks", pallet_id=pallet_id, wicket_id=wicket_id, started_s=time.time())

    def pick_phase(
        self,
        pick_id: int,
        phase: str,
        grip_mm: Sequence[float] | None = None,
        turned: bool | None = None,
        placed_seq: int | None = None,
        release_mm: float | None = None,
    ) -> None:
        """Written before the pick acts on it: `gripping` before the tool goes down to the pins (with the
        grip and whether it is turned half round), `carrying` once the grip is verified (with where a pitch
        axis sets the held pins for the release: a restart hangs the wicket as planned), `placing` before
        the release on the conveyor (with the placed_seq the PLC had: a restart tells from it whether the
        PLC was told of the placement)."""
        if phase not in PickPhase._value2member_map_:
            raise ValueError(f"no pick phase {phase!r}; expected one of {', '.join(PickPhase)}")
        self._record(
            "UPDATE picks SET phase = ?, grip_mm = COALESCE(?, grip_mm), turned = COALESCE(?, turned), "
            "placed_seq = COALESCE(?, placed_seq), release_mm = COALESCE(?, release_mm) WHERE id = ?",
            (
                phase,
                None if grip_mm is None else json.dumps([float(v) for v in grip_mm]),
                None if turned is None else int(turned),
                placed_seq,
                release_mm,
                pick_id,
            ),
            keep=True,
        )

    def pick_ended(
        self,
        pick_id: int,
        outcome: str,
        cycle_s: float | None,
        captures: int,
        grip_mm: Sequence[float] | None = None,
        error: str | None = None,
        image: str | None = None,
        pushes: int = 0,
    ) -> None:
        """`image`: a skipped wicket's last capture, saved (its path in the images folder). `pushes`: the
        leaning pins pushed upright before the grip."""
        self._record(
            "UPDATE picks SET ended_s = ?, outcome = ?, cycle_s = ?, captures = ?, grip_mm = COALESCE(?, grip_mm), "
            "error = ?, image = ?, pushes = ? WHERE id = ?",
            (
                time.time(),
                outcome,
                cycle_s,
                captures,
                None if grip_mm is None else json.dumps([float(v) for v in grip_mm]),
                error,
                image,
                pushes,
                pick_id,
            ),
            keep=True,
        )

    def event(
        self,
        kind: str,
        state: str | None = None,
        mode: str | None = None,
        alarm: int | None = None,
        detail: str | None = None,
    ) -> int:
        """A state change, a mode change, an alarm or a command, as it happens."""
        return self._insert(
            "events", keep=True, at_s=time.time(), kind=kind, state=state, mode=mode, alarm=alarm, detail=detail
        )

    # ------------------------------------------------------------------ reading
    def open_pallet(self) -> OpenPallet | None:
        """The newest pallet not ended, with what a restart needs to resume it; None if every pallet ended."""
        with self._lock:
            row = self._db.execute(
                "SELECT id, plc_seq FROM pallets WHERE ended_s IS NULL ORDER BY id DESC LIMIT 1"
            ).fetchone()
            if row is None:
                return None
            settled = [
                json.loads(r["marker_mm"])
                for r in self._db.execute(  # a failed try is tried again
                    "SELECT w.marker_mm FROM picks p JOIN wickets w ON w.id = p.wicket_id "
                    "WHERE p.pallet_id = ? AND p.ended_s IS NOT NULL AND p.outcome NOT LIKE 'failed%'",
                    (row["id"],),
                )
            ]
            under_way = self._db.execute(
                "SELECT p.id, p.wicket_id, w.recipe, w.marker_mm, p.phase, p.grip_mm, p.turned, p.placed_seq, "
                "p.release_mm FROM picks p "
                "JOIN wickets w ON w.id = p.wicket_id WHERE p.pallet_id = ? AND p.ended_s IS NULL ORDER BY p.id DESC "
                "LIMIT 1",
                (row["id"],),
            ).fetchone()
        if under_way is not None:
            under_way = dict(under_way)
            for key in ("marker_mm", "grip_mm"):
                under_way[key] = None if under_way[key] is None else json.loads(under_way[key])
        return OpenPallet(int(row["id"]), int(row["plc_seq"]), settled, under_way)

    def ended_picks(self, pallet_id: int) -> list[dict[str, Any]]:
        """A pallet's ended picks in the order they ended, each with its wicket's recipe and marker."""
        with self._lock:
            rows = self._db.execute(
                "SELECT p.id, p.pallet_id, p.wicket_id, w.recipe, w.marker_mm, p.outcome, p.captures, p.image, "
                "p.ended_s FROM picks p JOIN wickets w ON w.id = p.wicket_id "
                "WHERE p.pallet_id = ? AND p.ended_s IS NOT NULL ORDER BY p.ended_s, p.id",
                (pallet_id,),
            ).fetchall()
        return [{**dict(r), "marker_mm": json.loads(r["marker_mm"])} for r in rows]

    def rows(
        self,
        table: str,
        since_s: float | None = None,
        limit: int | None = None,
        starting: dict[str, str] | None = None,
        **equal: Any,
    ) -> list[dict[str, Any]]:
        """Rows of a table (pallets, wickets, captures, picks, events) in the order written: filtered on
        equal columns, on columns `starting` with a text, on time (the newest `limit` of them)."""
        if table not in TABLES:
            raise KeyError(f"no table {table!r}; expected pallets, wickets, captures, picks or events")
        starting = starting or {}
        if not all(column.isidentifier() for column in [*equal, *starting]):
            raise KeyError(f"filter columns must be plain names, got {sorted([*equal, *starting])}")
        clauses = [f"{column} = ?" for column in equal] + [f"{column} LIKE ? ESCAPE '\\'" for column in starting]
        values = [*equal.values(), *(_like_prefix(text) for text in starting.values())]
        if since_s is not None:
            clauses.append(f"{TIME_COLUMNS[table]} >= ?")
            values.append(since_s)
        query = f"SELECT * FROM {table}" + (f" WHERE {' AND '.join(clauses)}" if clauses else "") + " ORDER BY id DESC"
        if limit is not None:
            query += f" LIMIT {int(limit)}"
        with self._lock:
            try:
                return [dict(r) for r in reversed(self._db.execute(query, values).fetchall())]
            except sqlite3.OperationalError as error:  # a column the table does not have
                raise KeyError(f"{table}: {error}") from None

    def integrity(self) -> str:
        with self._lock:
            return str(self._db.execute("PRAGMA integrity_check").fetchone()[0])

    def size_bytes(self) -> int:
        """The file and its write-ahead log on disk."""
        return sum(p.stat().st_size for p in (self.path, self.path.with_name(self.path.name + "-wal")) if p.exists())

    # ------------------------------------------------------------------ retention
    def prune(self, max_age_s: float, max_bytes: int) -> int:
        """Delete ended pallets older than `max_age_s`, then the oldest ended ones while the journal is
        larger than `max_bytes` (the open pallet is never touched), with the events before the oldest
        pallet kept; one pallet per transaction, so the cell's writes wait milliseconds. How many went."""
        deleted = 0
        cutoff = time.time() - max_age_s
        while True:
            with self._lock:
                oldest = self._db.execute(
                    "SELECT id, ended_s FROM pallets WHERE ended_s IS NOT NULL ORDER BY id LIMIT 1"
                ).fetchone()
            if oldest is None or (oldest["ended_s"] >= cutoff and self._live_bytes() <= max_bytes):
                break
            with self._write() as db:
                for table in ("captures", "picks", "wickets"):
                    db.execute(f"DELETE FROM {table} WHERE pallet_id = ?", (oldest["id"],))
                db.execute("DELETE FROM pallets WHERE id = ?", (oldest["id"],))
            deleted += 1
        with self._write() as db:
            kept = db.execute("SELECT MIN(started_s) FROM pallets").fetchone()[0] if deleted else None
            db.execute("DELETE FROM events WHERE at_s < ?", (max(cutoff, kept or cutoff),))
        with self._lock:
            try:
                self._db.executescript("PRAGMA incremental_vacuum;")  # a script steps it to the end: every free page
                self._db.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchall()
            except sqlite3.Error as error:
                raise JournalError(f"journal {self.path}: cannot be vacuumed: {error}") from error
        return deleted

    def _live_bytes(self) -> int:
        """Pages in use: the free ones go back to the file system at the vacuum, the log at the checkpoint."""
        with self._lock:
            pages, free, size = (
                self._db.execute(f"PRAGMA {p}").fetchone()[0] for p in ("page_count", "freelist_count", "page_size")
            )
        return int((pages - free) * size)


def _disk_full(error: JournalError) -> bool:
    cause = error.__cause__
    return isinstance(cause, sqlite3.Error) and getattr(cause, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL


def _like_prefix(text: str) -> str:
    return text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_") + "%"


def pick_result(row: dict[str, Any]) -> PickResult:
    """An ended pick of `Journal.ended_picks` as the cell's result."""
    return PickResult(
        row["recipe"],
        Outcome.parse(row["outcome"]),
        row["captures"] or 0,
        marker_mm=row["marker_mm"],
        image=row["image"],
    )
