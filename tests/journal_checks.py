"""The journal on a disk that really fills: a small tmpfs mounted in a private mount namespace.

A child process opens the journal with a reserve, fills the disk, records the end of its pick and
the hold, and is killed with SIGKILL; the check then opens the journal again, looks for those
records, frees the disk and sees new work recorded again. Run by tests/test_journal.py; prints one
JSON object.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from cell.alarms import DiskFull, JournalError
from cell.journal import RESERVE_SUFFIX, Journal
from simulators.netns import private_mounts

DISK_KB = 1024
RESERVE_BYTES = 256 * 1024
FILLER = "filler"


def _fill(folder: Path) -> None:
    """Write the filler until the file system refuses: the disk is full from here."""
    with open(folder / FILLER, "wb", buffering=0) as filler:
        try:
            while filler.write(bytes(4096)):
                pass
        except OSError:
            pass


def _error(call) -> dict:
    """What a journal call raised: its kind and, for a full disk, whether the record was written."""
    try:
        call()
    except DiskFull as error:
        return {"raised": "DiskFull", "written": error.written}
    except JournalError as error:
        return {"raised": "JournalError", "message": str(error)}
    return {"raised": None}


def child(folder: Path) -> None:
    """Work, fill the disk, record the work done and the hold, then die by SIGKILL."""
    journal = Journal(folder / "journal.sqlite", reserve_bytes=RESERVE_BYTES)
    pallet = journal.pallet_started(plc_seq=3)
    pick = journal.pick_started(pallet, journal.wicket_found(pallet, "s2-small", [1.0, 2.0, 3.0]))
    journal.pick_phase(pick, "placing", placed_seq=7)
    seen: dict[str, object] = {"reserve_made": (folder / ("journal.sqlite" + RESERVE_SUFFIX)).stat().st_size}
    _fill(folder)
    seen["new_work_on_the_full_disk"] = _error(lambda: journal.pick_started(pallet, 1))
    seen["pick_end"] = _error(lambda: journal.pick_ended(pick, "delivered", 8.2, 3))
    seen["hold"] = _error(lambda: journal.event("state", state="HELD", alarm=70))
    seen["new_work_on_the_reserve"] = _error(lambda: journal.pick_started(pallet, 1))
    seen["reserve_left"] = (folder / ("journal.sqlite" + RESERVE_SUFFIX)).exists()
    seen["unwritten"] = journal.unwritten
    print(json.dumps(seen), flush=True)
    os.kill(os.getpid(), signal.SIGKILL)


def main() -> int:
    assert private_mounts(), "run me inside simulators.netns.command's namespaces"
    folder = Path(tempfile.mkdtemp(prefix="journal-full-"))
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={DISK_KB}k", "tmpfs", str(folder)], check=True)
    try:
        killed = subprocess.run(
            [sys.executable, "-m", "tests.journal_checks", "child", str(folder)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert killed.stdout.strip(), f"the writer printed nothing: {killed.stderr[-3000:]}"
        before_kill = json.loads(killed.stdout.strip().splitlines()[-1])
        journal = Journal(folder / "journal.sqlite", reserve_bytes=RESERVE_BYTES)  # the disk still full
        after_kill = {
            "exit": killed.returncode,
            "on_reserve_at_open": journal.on_reserve,
            "picks": [(p["outcome"], p["cycle_s"], p["placed_seq"]) for p in journal.rows("picks")],
            "events": [(e["state"], e["alarm"]) for e in journal.rows("events")],
            "integrity": journal.integrity(),
        }
        (folder / FILLER).unlink()
        pallet = journal.rows("pallets")[0]["id"]
        freed = {
            "new_pick": journal.pick_started(pallet, journal.rows("wickets")[0]["id"]),
            "on_reserve": journal.on_reserve,
            "reserve_bytes": (folder / ("journal.sqlite" + RESERVE_SUFFIX)).stat().st_size,
        }
        journal.close()
    finally:
        subprocess.run(["umount", str(folder)], check=False)
        folder.rmdir()
    print(json.dumps({"reserve": {"before_kill": before_kill, "after_kill": after_kill, "freed": freed}}))
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["child"]:
        child(Path(sys.argv[2]))  # ends by SIGKILL
    else:
        sys.exit(main())
