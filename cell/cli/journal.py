"""`wicket-cell journal`: what the cell recorded (pallets, picks, alarms, captures, events, and the wickets
left on the pallets it ended), as a table or CSV.

It reads the journal beside the running cell without disturbing it. Filters: a pallet, a pick's
result, a time (an ISO date or time, or an age such as 2h or 3d), the newest N rows. `left` lists,
for each ended pallet, every wicket the cell left on it: where its marker was, why, and its last
capture (a PNG in the images folder beside the journal).
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from cell.config import load_cell
from cell.daemon import IMAGES_FOLDER, JOURNAL_FILE
from cell.journal import Journal, pick_result
from cell.results import left_behind

VIEWS = {  # the columns a person reads first, per view
    "pallets": ("id", "plc_seq", "started", "ended", "status", "delivered", "wickets_left"),
    "picks": ("id", "pallet_id", "wicket_id", "started", "outcome", "cycle_s", "captures", "phase", "grip_mm", "error"),
    "alarms": ("id", "at", "state", "mode", "alarm"),
    "captures": ("id", "pallet_id", "wicket_id", "taken", "name", "result", "image"),
    "events": ("id", "at", "kind", "state", "mode", "alarm", "detail"),
    "left": ("pallet_id", "wicket_id", "recipe", "marker_mm", "reason", "image"),
}
TIMES = ("started_s", "ended_s", "taken_s", "at_s", "found_s")
AGE = re.compile(r"(\d+(?:\.\d+)?)([smhd])")
UNIT_S = {"s": 1, "m": 60, "h": 3600, "d": 86400}
CELL_WIDTH = 60  # a table's cells are cut to this many characters


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("view", choices=sorted(VIEWS))
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--config", type=Path, help="the cell.yaml (its daemon.state_dir holds the journal)")
    where.add_argument("--journal", type=Path, help="the journal file itself")
    parser.add_argument("--pallet", type=int, help="only this pallet (its id in the journal)")
    parser.add_argument("--result", choices=("delivered", "skipped", "failed"), help="picks: only this result")
    parser.add_argument("--since", help="only from then: 2026-12-01, 2026-12-01T06:00, or an age: 30m, 2h, 7d")
    parser.add_argument("--limit", type=int, default=50, help="the newest N rows (default %(default)s; 0: all)")
    parser.add_argument("--csv", action="store_true", help="CSV on stdout, every column, times as ISO 8601")
    args = parser.parse_args(argv)
    if args.result and args.view != "picks":
        parser.error("--result filters picks only")
    if args.since and args.view == "left":
        parser.error("--since does not filter left (give --pallet, or --limit for the newest)")
    path = args.journal if args.journal else load_cell(args.config).state_dir / JOURNAL_FILE
    since_s = _since(args.since, parser) if args.since else None
    journal = Journal(path, readonly=True)
    try:
        rows = _query(journal, args.view, args.pallet, args.result, since_s, args.limit or None)
    finally:
        journal.close()
    rows = [_readable(row) for row in rows]
    if args.csv:
        writer = csv.DictWriter(sys.stdout, fieldnames=list(rows[0]) if rows else list(VIEWS[args.view]))
        writer.writeheader()
        writer.writerows(rows)
    else:
        width = None if args.view == "left" else CELL_WIDTH  # a reason and a path are read whole
        print(_table(rows, VIEWS[args.view], width) if rows else f"no {args.view} in {path} with these filters")
    return 0


def _query(
    journal: Journal, view: str, pallet: int | None, result: str | None, since_s: float | None, limit: int | None
) -> list[dict[str, Any]]:
    equal: dict[str, Any] = {}
    if pallet is not None:
        equal["id" if view == "pallets" else "pallet_id"] = pallet
    if view == "alarms":  # each time an alarm was raised: a state entered with an alarm other than the one before
        if pallet is not None:
            raise SystemExit("wicket-cell journal: --pallet does not filter alarms (they belong to the cell)")
        events = journal.rows("events", since_s=since_s, kind="state")
        raised, previous = [], 0
        for event in events:
            if event["alarm"] and event["alarm"] != previous:
                raised.append(event)
            previous = event["alarm"] or 0
        return raised[-limit:] if limit else raised
    if view == "left":
        return _left(journal, pallet, limit)
    if view == "events" and pallet is not None:
        raise SystemExit("wicket-cell journal: --pallet does not filter events (they belong to the cell)")
    return journal.rows(view, since_s=since_s, limit=limit, starting={"outcome": result} if result else None, **equal)


def _left(journal: Journal, pallet: int | None, limit: int | None) -> list[dict[str, Any]]:
    """Each wicket left on an ended pallet (or this one): its last pick's record, the reason and image read out."""
    pallets = journal.rows("pallets", id=pallet) if pallet is not None else journal.rows("pallets")
    left = []
    for row in pallets:
        if row["ended_s"] is None:
            continue
        picks = journal.ended_picks(row["id"])
        results = [pick_result(p) for p in picks]
        kept = {id(r) for r in left_behind(results)}
        for pick, result in zip(picks, results, strict=True):
            if id(result) in kept:
                assert result.outcome is not None
                image = pick["image"] and str(journal.path.parent / IMAGES_FOLDER / pick["image"])
                left.append(
                    {
                        **pick,
                        "marker_mm": [round(v) for v in pick["marker_mm"]],
                        "reason": result.outcome.reason,
                        "image": image,
                    }
                )
    return left[-limit:] if limit else left


def _since(text: str, parser: argparse.ArgumentParser) -> float:
    age = AGE.fullmatch(text)
    if age:
        return time.time() - float(age.group(1)) * UNIT_S[age.group(2)]
    try:
        moment = datetime.fromisoformat(text)
    except ValueError:
        parser.error(f"--since: expected an ISO date or time (2026-12-01T06:00) or an age (30m, 2h, 7d), got {text!r}")
    return (moment if moment.tzinfo else moment.astimezone()).timestamp()


def _readable(row: dict[str, Any]) -> dict[str, Any]:
    """Times as ISO 8601 (UTC) under names without the _s; everything else as written."""
    out: dict[str, Any] = {}
    for key, value in row.items():
        if key in TIMES:
            out[key.removesuffix("_s")] = (
                None if value is None else datetime.fromtimestamp(value, UTC).isoformat(timespec="seconds")
            )
        else:
            out[key] = round(value, 2) if isinstance(value, float) else value
    return out


def _table(rows: list[dict[str, Any]], columns: tuple[str, ...], width: int | None) -> str:
    cells = [[("" if row.get(c) is None else str(row.get(c)))[:width] for c in columns] for row in rows]
    widths = [max(len(c), *(len(line[i]) for line in cells)) for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(line, widths, strict=True)) for line in cells]
    return "\n".join(lines)
