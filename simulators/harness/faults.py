"""Faults injected into the digital twin while `wicket-cell run` works a pallet: the fault matrix,
the kill -9 run and the long run of `wicket-cell bench faults` and of the daemon's tests.

A fault is injected when the cycle reaches a phase, read off the daemon's journal (the newest
capture, the pick under way and its phase) and the twin (whether the gripper holds a wicket, a
closing just done). The cell must reach the fault's defined PackML state with its alarm, recover
through the PLC's commands, and in the end have picked nothing twice, lost no record and kept its
journal intact. Everything runs inside the twin's private network namespace; for a full disk the
state folder lies on a small tmpfs mounted in that namespace's own mounts, so the full disk is real.
"""

from __future__ import annotations

import random
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

from cell.captures import CAMERA_RETRIES, ShotKind
from cell.config import load_cell
from cell.journal import Journal, PickPhase
from simulators import netns, progress
from simulators.cell.twin import AXIS_CONTROL_PORT, HOST, PLC_CONTROL_PORT, TWIN_CONTROL_PORT
from simulators.control import SimulatorControl
from simulators.harness.run import TWIN_CONFIG
from simulators.harness.service import CellService
from simulators.process import simulator, wait_until
from simulators.ur.control import URControl


class FaultPhase(StrEnum):
    """Where in the cycle a fault is injected, as the journal and the twin show it."""

    SHOTS = "shots"  # the overview or reference shots
    RECENTERING = "recentering"  # the close-ups of a wicket's pins
    APPROACH = "approach"  # the tool going down to the pins
    GRIP = "grip"  # the moment the fingers closed
    TRANSFER = "transfer"  # the wicket carried to the conveyor
    PLACE = "place"  # about to be released on it


PHASES = tuple(FaultPhase)
RESTING = ("HELD", "ABORTED", "SUSPENDED", "STOPPED", "COMPLETE", "IDLE")
ACTING_WAIT_S = 120.0  # how long a cell still acting on a fault (ABORTING, HOLDING, ...) is waited for past the window
STAYS_S = 3.0  # recovered: back in Execute and still there this long after
STATE_MB = 24  # the daemon's tmpfs: room for the journal and some failed captures


@dataclass(frozen=True)
class Fault:
    name: str
    inject: Callable[[TwinCell], None]
    clear: Callable[[TwinCell], None]
    expected: tuple[tuple[str, int], ...]  # the defined end states and alarms; EXECUTE, 0: the cell rides it out
    active_s: float = 3.0  # how long the cause lasts before it is cleared
    phases: tuple[str, ...] = tuple(FaultPhase)  # where it means what `expected` says


def _nothing(cell: TwinCell) -> None:
    return None


def _ur(name: str, **detail: Any) -> Callable[[TwinCell], None]:
    def act(cell: TwinCell) -> None:
        cell.ur.request("fault", name=name, **detail)

    return act


def _plc(name: str, **detail: Any) -> Callable[[TwinCell], None]:
    def act(cell: TwinCell) -> None:
        cell.plc.request("fault", name=name, **detail)

    return act


def _pallet(action: str) -> Callable[[TwinCell], None]:
    def act(cell: TwinCell) -> None:
        cell.plc.request("pallet", action=action)

    return act


def _axis(name: str, **detail: Any) -> Callable[[TwinCell], None]:
    def act(cell: TwinCell) -> None:
        cell.axis.request("fault", name=name, **detail)

    return act


def _camera_loss(ratio: float) -> Callable[[TwinCell], None]:
    def act(cell: TwinCell) -> None:
        cell.twin.request("camera_loss", ratio=ratio)

    return act


def _camera_dark_s() -> float:
    """How long the camera stays dark: past the capture and its retry at cell-twin.yaml's capture
    timeout, so that the hold on the second timeout comes within the window a row waits for a state
    (the outage and 5 s). At 15 s with a 10 s timeout, the hold came at 20 s and read as ridden out."""
    return (CAMERA_RETRIES + 1) * load_cell(TWIN_CONFIG).file.capture.timeout_s + 5.0


def _release_emergency_stop(cell: TwinCell) -> None:
    cell.ur.request("release_emergency_stop")


FAULTS = {
    f.name: f
    for f in (
        # a drop that cuts a command short holds; one between commands is reconnected (the arm was at rest)
        Fault("rtde_dropped", _ur("drop_rtde", seconds=2.0), _nothing, (("HELD", 41), ("EXECUTE", 0))),
        Fault("stream_stalled", _ur("stall_stream", seconds=2.0), _nothing, (("HELD", 42),)),
        Fault("protective_stop", _ur("protective_stop"), _nothing, (("HELD", 45),)),
        Fault("emergency_stop", _ur("emergency_stop"), _release_emergency_stop, (("ABORTED", 46),)),
        Fault("watchdog_expired", _ur("lose_kicks", seconds=2.0), _nothing, (("HELD", 44),)),
        Fault("plc_silent", _plc("silent"), _plc("clear"), (("ABORTED", 48),), active_s=5.0),
        Fault(
            "plc_late", _plc("late", seconds=0.2), _plc("clear"), (("EXECUTE", 0),)
        ),  # within the link's 0.5 s request timeout
        Fault("plc_exceptions", _plc("exceptions", count=5), _nothing, (("EXECUTE", 0),)),
        Fault("plc_garbage", _plc("wrong_transaction_id", count=3), _nothing, (("EXECUTE", 0),)),
        Fault("plc_heartbeat_frozen", _plc("frozen_heartbeat"), _plc("clear"), (("ABORTED", 48),), active_s=5.0),
        Fault("camera_packet_loss", _camera_loss(0.02), _camera_loss(0.0), (("EXECUTE", 0),), active_s=6.0),
        Fault("camera_timeout", _camera_loss(1.0), _camera_loss(0.0), (("HELD", 42),), active_s=_camera_dark_s()),
        # the line: a pallet exchanged as the contract has it (once the tool is clear of the pallet zone; the
        # cell starts the new pallet at its next entry), and one pulled out under the tool (the interlock
        # broken: the arm stopped, held; the line then brings another pallet)
        Fault("pallet_exchanged", _pallet("arrive"), _nothing, (("EXECUTE", 0),)),
        Fault(
            "pallet_pulled",
            _pallet("pull"),
            _pallet("arrive"),
            (("HELD", 63),),
            phases=(FaultPhase.RECENTERING, FaultPhase.APPROACH, FaultPhase.GRIP),  # with the tool in the zone
        ),
        Fault("disk_full", lambda cell: cell.fill_disk(), lambda cell: cell.free_disk(), (("HELD", 70),)),
        # the gripper's pitch axis (docs/pitch-axis.md): its drive faults (reset at Unhold, the operator's
        # command); a carriage jammed while it moves (a following error), or standing still meanwhile (ridden
        # out); a drive that stops answering; an encoder that lost its count (homed again at Unhold, unless
        # the fingers hold a wicket: then a person takes it out first)
        Fault("axis_drive_fault", _axis("drive_fault"), _nothing, (("HELD", 49),)),
        Fault("axis_jam", _axis("jam"), _axis("jam", on=False), (("HELD", 49), ("EXECUTE", 0))),
        Fault("axis_silent", _axis("silent"), _axis("silent", on=False), (("HELD", 41), ("HELD", 42), ("EXECUTE", 0))),
        Fault("axis_lost_home", _axis("lose_home"), _nothing, (("HELD", 43),)),
    )
}


@dataclass
class Injection:
    fault: str
    phase: str  # aimed at
    seen_phase: str | None  # the phase the journal and the twin showed at the injection
    state: str  # the first resting state after it (EXECUTE: none)
    alarm: int
    expected: tuple[tuple[str, int], ...]
    recovered: bool
    seconds_to_state: float | None

    @property
    def ok(self) -> bool:
        return (self.state, self.alarm) in self.expected and self.recovered


@dataclass
class Outcome:
    """How a run ended, as the twin and the journal tell it."""

    end_state: str
    deliveries: int
    delivered_twice: list[str]  # "pallet P wicket W"
    lost: int  # wickets let go off the pallet (one let go over the pallet after a failed grip lies there still)
    touches: int
    journal_delivered: int
    picks_open: int
    integrity: str
    injections: list[Injection] = field(default_factory=list)
    kills: list[dict[str, Any]] = field(default_factory=list)
    pallets: list[dict[str, Any]] = field(default_factory=list)
    journal_pallets: list[dict[str, Any]] = field(default_factory=list)  # how the journal saw each pallet end

    @property
    def problems(self) -> list[str]:
        """What makes the run unsound: something picked twice, lost or touched, a record lost, the journal broken."""
        found = [f"delivered twice: {self.delivered_twice}"] if self.delivered_twice else []
        found += [f"{self.lost} lost off the pallet"] if self.lost else []
        found += [f"{self.touches} touches"] if self.touches else []
        found += [f"{self.picks_open} picks left open"] if self.picks_open else []
        if self.journal_delivered != self.deliveries:
            found.append(f"the journal has {self.journal_delivered} delivered, the twin saw {self.deliveries}")
        return found + ([f"integrity: {self.integrity}"] if self.integrity != "ok" else [])

    @property
    def sound(self) -> bool:
        return not self.problems

    def as_dict(self) -> dict[str, Any]:
        return {
            **asdict(self),
            "sound": self.sound,
            "problems": self.problems,
            "injections": [{**asdict(i), "ok": i.ok} for i in self.injections],
        }


class TwinCell:
    """The twin and the daemon, with the controls a line engineer's test bench would have."""

    def __init__(
        self, seed: int, pallet: str, speedup: float, tmpfs: bool = False, keep_log: Path | None = None
    ) -> None:
        """`tmpfs`: the state folder on a small file system of the daemon's own, which a full disk can
        be made of (it goes with the daemon: not for runs that kill it). `keep_log`: where the daemon's
        log is copied at the end (the rest of the work folder goes)."""
        self.args = ("--seed", str(seed), "--pallet", pallet, "--speedup", str(speedup))
        self.work = Path(tempfile.mkdtemp(prefix="wicket-faults-"))
        self.state_dir = self.work / "state"
        self.state_dir.mkdir()
        self.tmpfs = tmpfs
        if tmpfs:
            if not netns.private_mounts():
                raise RuntimeError("a full disk is made of a tmpfs: run inside simulators.netns.command's namespaces")
            subprocess.run(
                ["mount", "-t", "tmpfs", "-o", f"size={STATE_MB}m", "tmpfs", str(self.state_dir)], check=True
            )
        self.service = CellService(self.state_dir, self.work / "daemon.log")
        self.keep_log = keep_log

    def __enter__(self) -> TwinCell:
        self._twin = simulator("cell", *self.args)
        self.twin_process = self._twin.__enter__()
        self.plc, self.twin, self.ur, self.axis = (
            SimulatorControl(HOST, PLC_CONTROL_PORT),
            SimulatorControl(HOST, TWIN_CONTROL_PORT),
            URControl("127.0.0.1"),
            SimulatorControl(HOST, AXIS_CONTROL_PORT),
        )
        self.service.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.service.close()
        for control in (self.plc, self.twin, self.ur, self.axis):
            control.close()
        self._twin.__exit__(None, None, None)
        if self.keep_log is not None and (self.work / "daemon.log").exists():
            self.keep_log.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(self.work / "daemon.log", self.keep_log)
        if self.tmpfs:
            subprocess.run(["umount", str(self.state_dir)], check=False)
        shutil.rmtree(self.work, ignore_errors=True)

    # ------------------------------------------------------------------ what the cell is doing
    def state(self) -> tuple[str, int]:
        status = self.service.status() or {}
        return status.get("state", "DOWN"), int(status.get("alarm", 0))

    def truth(self) -> dict[str, Any]:
        return self.twin.request("truth")

    def journal(self) -> Journal:
        """The daemon's journal, read beside it."""
        return Journal(self.state_dir / "journal.sqlite", readonly=True)

    def phase(self, journal: Journal) -> str | None:
        picks, captures = journal.rows("picks", limit=1), journal.rows("captures", limit=1)
        pick = picks[-1] if picks and picks[-1]["ended_s"] is None else None
        if pick is not None and pick["phase"] == PickPhase.PLACING:
            return FaultPhase.PLACE
        if pick is not None and pick["phase"] == PickPhase.CARRYING:
            return FaultPhase.TRANSFER
        if pick is not None and pick["phase"] == PickPhase.GRIPPING:
            return FaultPhase.APPROACH
        shot = ShotKind.of(captures[-1]["name"]) if captures else None
        if pick is not None and shot == ShotKind.WICKET:
            return FaultPhase.RECENTERING
        return FaultPhase.SHOTS if shot in (ShotKind.OVERVIEW, ShotKind.REFERENCE) else None

    def wait_phase(self, phase: str, timeout_s: float) -> str | None:
        """Until the cycle is in `phase` (grip: the moment the fingers closed); the phase seen, or None."""
        deadline = time.monotonic() + timeout_s
        journal = None
        try:
            while time.monotonic() < deadline:
                state = self.state()[0]
                if state == "COMPLETE":
                    return None
                if state in RESTING:  # an earlier fault's aftermath: back to work first
                    self.to_work(max(deadline - time.monotonic(), 1.0))
                    continue
                journal = journal or self.journal()
                seen = self.phase(journal)
                if phase == FaultPhase.GRIP and seen == FaultPhase.APPROACH:
                    closings = len(self.truth()["grips"])
                    while time.monotonic() < deadline and len(self.truth()["grips"]) == closings:
                        time.sleep(0.01)
                    return FaultPhase.GRIP
                if seen == phase:
                    return seen
                time.sleep(0.02)
        finally:
            if journal is not None:
                journal.close()
        return None

    # ------------------------------------------------------------------ driving it from the PLC
    def command(self, name: str) -> None:
        self.plc.request("command", name=name)

    def to_work(self, timeout_s: float = 120.0) -> str:
        """The PLC's commands from whatever state the cell rests in back to Execute (or Complete)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            state, _ = self.state()
            if state in ("EXECUTE", "COMPLETE"):
                return state
            step = {"HELD": "Unhold", "ABORTED": "Clear", "STOPPED": "Reset", "IDLE": "Start"}.get(state)
            if step is not None:
                self.command(step)
                try:
                    # waited on within this pass of the loop
                    wait_until(lambda: self.state()[0] != state, 8.0, f"leaving {state}", poll_s=0.1)  # noqa: B023
                except TimeoutError:  # refused for now (a protective stop unlocks after 5 s): again
                    pass
            else:
                time.sleep(0.1)
        return self.state()[0]

    def wait_rest(self, window_s: float) -> tuple[str, int, float | None]:
        """The first resting state within `window_s`, its alarm and when; EXECUTE if the cell rode it out.
        A cell still acting on the fault when the window ends (ABORTING, HOLDING: slower on a busy machine) is
        waited for, up to ACTING_WAIT_S more: an acting state ends by itself."""
        started = time.monotonic()
        while time.monotonic() - started < window_s or (
            self.state()[0].endswith("ING") and time.monotonic() - started < window_s + ACTING_WAIT_S
        ):
            state, alarm = self.state()
            if state in RESTING:
                return state, alarm, time.monotonic() - started
            time.sleep(0.05)
        state, alarm = self.state()
        return state, alarm, None

    # ------------------------------------------------------------------ a full disk
    def fill_disk(self) -> None:
        """Fill the state folder's tmpfs: every write after this fails with ENOSPC."""
        assert self.tmpfs, "a full disk needs the state folder on its tmpfs"
        with (self.state_dir / "filler").open("wb") as filler:
            try:
                while True:
                    filler.write(bytes(1 << 20))
                    filler.flush()
            except OSError:  # ENOSPC: full
                pass

    def free_disk(self) -> None:
        (self.state_dir / "filler").unlink(missing_ok=True)

    # ------------------------------------------------------------------ the end
    def outcome(self, end_state: str) -> Outcome:
        truth = self.truth()
        delivered = [_delivered(d) for d in truth["deliveries"]]
        journal = self.journal()
        try:
            picks = journal.rows("picks")
            pallets = journal.rows("pallets")
            integrity = journal.integrity()
        finally:
            journal.close()
        return Outcome(
            end_state,
            len(delivered),
            sorted({w for w in delivered if delivered.count(w) > 1}),
            sum(not d.get("on_pallet") for d in truth["drops"]),
            len(truth["collisions"]),
            sum(p["outcome"] == "delivered" for p in picks),
            sum(p["ended_s"] is None for p in picks),
            integrity,
            journal_pallets=pallets,
        )


def inject(cell: TwinCell, fault: Fault, phase: str, phase_timeout_s: float = 240.0) -> Injection:
    """One fault at one phase: inject, see where the cell ends up, clear the cause, recover from the PLC."""
    state = cell.to_work()
    if state != "EXECUTE":
        return Injection(fault.name, phase, None, state, 0, fault.expected, False, None)
    seen = cell.wait_phase(phase, phase_timeout_s)
    if seen is None:
        return Injection(fault.name, phase, None, "not reached", 0, fault.expected, False, None)
    injected = time.monotonic()
    fault.inject(cell)
    state, alarm, after_s = cell.wait_rest(fault.active_s + 5.0)
    time.sleep(
        max(0.0, fault.active_s - (time.monotonic() - injected))
    )  # as a person would: back to work once the cause is gone
    fault.clear(cell)
    recovered = cell.to_work() in ("EXECUTE", "COMPLETE") and cell.wait_rest(STAYS_S)[0] in ("EXECUTE", "COMPLETE")
    return Injection(fault.name, phase, seen, state, alarm, fault.expected, recovered, after_s)


def run_faults(
    plan: list[tuple[str, str]],
    kills: int,
    seed: int,
    pallet: str,
    speedup: float,
    rng_seed: int = 0,
    finish_s: float = 900.0,
    keep_log: Path | None = None,
) -> Outcome:
    """On one pallet: the (fault, phase) pairs one after the other, then SIGKILL of the daemon at
    `kills` random moments of its work (started again each time and brought back to Execute from
    the PLC), then the pallet to its end."""
    rng = random.Random(rng_seed)
    records: list[dict[str, Any]] = []
    with TwinCell(seed, pallet, speedup, tmpfs=any(name == "disk_full" for name, _ in plan), keep_log=keep_log) as cell:
        injections = []
        for fault, when in plan:
            progress.detail(f"injected at {when}")
            injections.append(inject(cell, FAULTS[fault], when))
        for _ in range(kills):
            if cell.to_work() == "COMPLETE":
                break
            time.sleep(rng.uniform(0.2, 6.0))
            journal = cell.journal()
            try:
                phase, state = cell.phase(journal), cell.state()[0]
            finally:
                journal.close()
            cell.service.kill()
            records.append({"phase": phase, "state": state, "held": cell.truth()["held"] is not None})
            cell.service.start()
            records[-1]["restarted_in"] = list(cell.state())
        progress.detail("the pallet to its end")
        end = _finish(cell, finish_s)
        outcome = cell.outcome(end)
    outcome.injections, outcome.kills = injections, records
    return outcome


def run_long(
    pallets: int, seed: int, pallet: str, speedup: float, pallet_timeout_s: float = 900.0, keep_log: Path | None = None
) -> Outcome:
    """`pallets` pallets back to back (Complete, a new pallet from the PLC, Reset, Start), with the
    daemon's memory and open files after each."""
    records: list[dict[str, Any]] = []
    with TwinCell(seed, pallet, speedup, keep_log=keep_log) as cell:
        end = "DOWN"
        for n in range(pallets):
            progress.doing(f"long run, pallet {n + 1} of {pallets}")
            if n:  # the line brings the next pallet; Reset and Start from the PLC work it
                cell.plc.request("pallet", action="arrive")
                brought = n + 1  # waited on within this pass of the loop
                wait_until(lambda: cell.truth().get("pallets") == brought, 60.0, "the next pallet", poll_s=0.2)  # noqa: B023
                cell.command("Reset")
                wait_until(lambda: cell.state()[0] == "IDLE", 120.0, "Idle", poll_s=0.1)
                cell.command("Start")
                wait_until(lambda: cell.state()[0] != "IDLE", 30.0, "the start", poll_s=0.1)
            before = len(cell.truth()["deliveries"])
            started = time.monotonic()
            end = _finish(cell, pallet_timeout_s)
            delivered = [_delivered(d) for d in cell.truth()["deliveries"][before:]]
            records.append(
                {
                    "pallet": n + 1,
                    "end_state": end,
                    "wall_s": round(time.monotonic() - started, 1),
                    "delivered": len(delivered),
                    "delivered_twice": sorted({w for w in delivered if delivered.count(w) > 1}),
                    **_footprint(cell),
                }
            )
            progress.advance()
            if end != "COMPLETE":
                break
        outcome = cell.outcome(end)
    # wicket numbers start again on every pallet: what was picked twice is judged per pallet
    outcome.delivered_twice = sorted({w for r in records for w in r["delivered_twice"]})
    outcome.pallets = records
    return outcome


def _delivered(delivery: dict[str, Any]) -> str:
    """A delivered wicket, told apart from those of the other pallets the line brought."""
    return f"pallet {delivery['pallet']} wicket {delivery['wicket']}"


def _finish(cell: TwinCell, timeout_s: float) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        state = cell.to_work(min(120.0, max(deadline - time.monotonic(), 1.0)))
        if state == "COMPLETE":
            return state
        time.sleep(0.5)
    return cell.state()[0]


def _footprint(cell: TwinCell) -> dict[str, Any]:
    """The daemon's resident memory and open file descriptors, from /proc."""
    assert cell.service.process is not None
    pid = cell.service.process.pid
    rss_kb = next(
        int(line.split()[1])
        for line in Path(f"/proc/{pid}/status").read_text().splitlines()
        if line.startswith("VmRSS:")
    )
    return {
        "rss_mb": round(rss_kb / 1024, 1),
        "open_files": len(list(Path(f"/proc/{pid}/fd").iterdir())),
        "threads": len(list(Path(f"/proc/{pid}/task").iterdir())),
    }
