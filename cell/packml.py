"""The cell's PackML state machine (ISA-TR88.00.02), on `transitions`, run from one thread.

Everything that happens (a PLC command, a mode request, the end of an acting state's work, a
fault) is an event on one queue; one thread takes them in order and is the only one that touches
the machine, so no timer or device thread races it. Work never runs in a callback: entering an
acting state (Resetting, Starting, ...) or Execute hands that state's work to one worker thread,
which posts `state_complete` when done or a fault when it fails. Suspended may have work too: it
waits for the line to be ready again and then unsuspends by itself. State, mode and alarm are
mirrored to the PLC after every event, and every PLC command is answered: accepted, refused in
this state, or (by the PLC driver) unknown.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import structlog
from transitions import Machine, MachineError

from cell.alarms import EXPECTED_ERRORS, NO_ALARM, CellError, LineNotReady, alarm_code
from drivers.errors import EmergencyStop, PlcHeartbeatLost, SafetyFault
from drivers.plc_interface import CommandResult, Mode, State

log = structlog.get_logger("cell.packml")

S = State
ACTING = {
    S.RESETTING,
    S.STARTING,
    S.COMPLETING,
    S.STOPPING,
    S.ABORTING,
    S.CLEARING,
    S.HOLDING,
    S.UNHOLDING,
    S.SUSPENDING,
    S.UNSUSPENDING,
}
# The PackML commands, each from the states it is allowed in, to the state it leads to.
COMMANDS: dict[str, tuple[set[State], State]] = {
    "reset": ({S.COMPLETE, S.STOPPED}, S.RESETTING),
    "start": ({S.IDLE}, S.STARTING),
    "stop": (
        {
            S.IDLE,
            S.STARTING,
            S.EXECUTE,
            S.COMPLETING,
            S.COMPLETE,
            S.RESETTING,
            S.HOLDING,
            S.HELD,
            S.UNHOLDING,
            S.SUSPENDING,
            S.SUSPENDED,
            S.UNSUSPENDING,
        },
        S.STOPPING,
    ),
    "hold": ({S.EXECUTE, S.SUSPENDED}, S.HOLDING),
    "unhold": ({S.HELD}, S.UNHOLDING),
    "suspend": ({S.EXECUTE}, S.SUSPENDING),
    "unsuspend": ({S.SUSPENDED}, S.UNSUSPENDING),
    "abort": (set(S) - {S.ABORTING, S.ABORTED, S.CLEARING, S.UNDEFINED}, S.ABORTING),
    "clear": ({S.ABORTED}, S.CLEARING),
}
# Where each acting state goes when its work is done (`state_complete`).
COMPLETES = {
    S.RESETTING: S.IDLE,
    S.STARTING: S.EXECUTE,
    S.COMPLETING: S.COMPLETE,
    S.STOPPING: S.STOPPED,
    S.ABORTING: S.ABORTED,
    S.CLEARING: S.STOPPED,
    S.HOLDING: S.HELD,
    S.UNHOLDING: S.EXECUTE,
    S.SUSPENDING: S.SUSPENDED,
    S.UNSUSPENDING: S.EXECUTE,
    S.SUSPENDED: S.UNSUSPENDING,
}
WAITING = {S.SUSPENDED}  # resting states whose work, where the controller gives one, waits for their cause to clear
MODE_CHANGE_STATES = {S.STOPPED, S.IDLE, S.ABORTED, S.COMPLETE}
ABORT_ERRORS = (EmergencyStop, PlcHeartbeatLost, SafetyFault)  # safety or the line lost: Abort
SUSPEND_ERRORS = (LineNotReady,)  # upstream or downstream not ready: Suspend; every other fault: Hold
CLEARS_ALARM = {"reset", "clear", "unhold", "unsuspend"}  # a person or the line has dealt with the cause
# A lost connection is not a fault by itself: the link reconnects at once, and a PLC that stays
# unreachable is a PLC whose heartbeat is not seen, which aborts the cell after heartbeat_timeout_s.
PLC_EVENTS = {"heartbeat_lost": PlcHeartbeatLost}


@dataclass(frozen=True)
class Event:
    kind: str  # command | mode | pallet | advice | state_complete | execute_done | fault | ping
    detail: dict[str, Any] = field(default_factory=dict)


class Plc(Protocol):
    """What the state machine needs of the PLC link: mirroring and command answers."""

    def set_status(self, **changes: int) -> None: ...

    def acknowledge(self, command_seq: int, result: CommandResult) -> None: ...


Work = Callable[[threading.Event], None]  # gets the event that is set when the machine leaves its state


class UnitController:
    """The PackML unit: one event thread, one worker, the PLC mirrored."""

    # Set on the instance by transitions' Machine (model=self):
    state: str
    trigger: Callable[..., bool]
    may_trigger: Callable[[str], bool]

    def __init__(
        self,
        plc: Plc,
        work: dict[State, Work] | None = None,
        mode: Mode = Mode.PRODUCTION,
        on_state: Callable[[State, Mode, int], None] | None = None,
        on_pallet: Callable[[bool, int], CellError | None] | None = None,
    ) -> None:
        """`on_state` hears of every state entered (with the mode and alarm) before the state's work starts;
        `on_pallet` of every change of the PLC's pallet words (present, seq), on the event thread, and
        answers the error a change under the tool is (the cell holds where its arm may move)."""
        self.plc = plc
        self.work = work or {}
        self.on_state = on_state
        self.on_pallet = on_pallet
        self.mode = mode
        self.alarm = NO_ALARM
        self.alarm_text = ""  # the message of the error behind the alarm, for a person
        self.events: queue.Queue[Event | None] = queue.Queue()
        self.history: list[State] = []
        self._works: queue.Queue[tuple[State, Work | None, threading.Event] | None] = queue.Queue()
        self._worker = threading.Thread(target=self._work_in_turn, name="cell-work", daemon=True)
        self._leaving = threading.Event()  # set when the machine leaves the state whose work runs
        self._thread = threading.Thread(target=self._run, name="cell-packml", daemon=True)
        self._settled = threading.Condition()
        self._answered_ping = -math.inf  # monotonic time of the latest ping the event thread took off its queue
        self.machine = Machine(
            model=self,
            states=[s.name for s in State],
            initial=S.STOPPED.name,
            auto_transitions=False,
            send_event=True,
            after_state_change="_entered",
        )
        for trigger, (sources, target) in COMMANDS.items():
            self.machine.add_transition(trigger, [s.name for s in sources], target.name)
        for source, target in COMPLETES.items():
            self.machine.add_transition("state_complete", source.name, target.name)
        self.machine.add_transition("execute_done", S.EXECUTE.name, S.COMPLETING.name)
        # Clearing or aborting that fails (an e-stop still pressed) is back in Aborted: nothing else is safe.
        self.machine.add_transition("still_aborted", [S.CLEARING.name, S.ABORTING.name], S.ABORTED.name)
        self._mirror()

    @property
    def current(self) -> State:
        return State[self.state]

    # ------------------------------------------------------------------ the event thread
    def launch(self, held_by: Exception | None = None) -> None:
        """Start the event thread (`start` is the PackML command's trigger). `held_by`: the unit starts
        in Held with that alarm (the cell found something at start-up a person must look at)."""
        if held_by is not None:
            self.alarm, self.alarm_text = alarm_code(held_by), str(held_by)
            log.error("packml_held_at_start", alarm=self.alarm, error=str(held_by))
            self.machine.set_state(S.HELD.name)
            self._entered(None)
            self._mirror()
        self._worker.start()
        self._thread.start()

    @property
    def running(self) -> bool:
        """Whether the event thread is alive."""
        return self._thread.is_alive()

    def ping(self) -> None:
        """Ask the event thread to show that it takes events: the daemon feeds systemd's watchdog on the answer,
        since a thread alive but stuck (a deadlock, a callback that never returns) keeps the cell from acting
        on anything the PLC or its work tells it."""
        self.post(Event("ping", {"at": time.monotonic()}))

    def answered_since(self, at: float) -> bool:
        """Whether a ping posted at or after `at` (time.monotonic) has been taken by the event thread."""
        return self._answered_ping >= at

    def close(self) -> None:
        self.events.put(None)
        self._thread.join(timeout=5)
        while True:  # work not begun is dropped; the work under way ends with its device call
            try:
                self._works.get_nowait()
            except queue.Empty:
                break
        self._works.put(None)

    def _work_in_turn(self) -> None:
        """The states' work, one at a time in the order the states were entered. On a daemon thread: a
        work stuck in a call to a device that is gone must not keep the process from exiting once
        the cell is closed."""
        while (job := self._works.get()) is not None:
            self._do(*job)

    def post(self, event: Event) -> None:
        self.events.put(event)

    def advise(self, error: CellError) -> None:
        """Show this alarm to the PLC without a change of state (a Reset clears it)."""
        self.post(Event("advice", {"error": error}))

    def command(self, name: str, seq: int | None) -> None:
        """A PackML command; `seq` None: the cell's own (SIGTERM's Stop), answered to no one."""
        self.post(Event("command", {"name": name.lower(), "seq": seq}))

    def _run(self) -> None:
        while (event := self.events.get()) is not None:
            if event.kind == "ping":  # nothing changes: no mirroring, no one to wake
                self._answered_ping = event.detail["at"]
                continue
            try:
                self._handle(event)
            except Exception as error:  # a bug must not kill the only thread that runs the machine
                log.exception("packml_event_failed", kind=event.kind, error=str(error))
            self._mirror()
            with self._settled:
                self._settled.notify_all()

    def _handle(self, event: Event) -> None:
        if event.kind == "command":
            self._command(event.detail["name"], event.detail["seq"])
        elif event.kind == "mode":
            self._mode(Mode(int(event.detail["mode"])))
        elif event.kind in ("state_complete", "execute_done"):
            if State[event.detail["state"]] == self.current:  # late news of a state already left is dropped
                self.trigger(event.kind)
        elif event.kind == "advice":  # an alarm for a person that leaves the state as it is
            self._advise(event.detail["error"])
        elif event.kind == "pallet" and self.on_pallet is not None:
            broken = self.on_pallet(event.detail["present"], event.detail["seq"])
            if broken is not None:
                (self._fault if self.may_trigger("hold") else self._advise)(broken)
        elif event.kind == "fault":
            error, source = event.detail["error"], event.detail.get("state")
            if source is None or State[source] == self.current or isinstance(error, ABORT_ERRORS):
                self._fault(error)
            else:  # the work of a state already left (a Stop cut its move short): only safety still counts
                log.info("packml_fault_after_leaving", state=source, error=str(error))

    def _command(self, name: str, seq: int | None) -> None:
        try:
            self.trigger(name)
        except (MachineError, AttributeError):
            log.info("packml_command_refused", command=name, state=self.current.name)
            if seq is not None:
                self.plc.acknowledge(seq, CommandResult.REFUSED)
            return
        if name in CLEARS_ALARM:
            self.alarm, self.alarm_text = NO_ALARM, ""
        log.info("packml_command_accepted", command=name, state=self.current.name)
        if seq is not None:
            self.plc.acknowledge(seq, CommandResult.ACCEPTED)

    def _mode(self, mode: Mode) -> None:
        if self.current in MODE_CHANGE_STATES:
            self.mode = mode
            log.info("packml_mode", mode=mode.name)
        else:
            log.info("packml_mode_refused", mode=mode.name, state=self.current.name)

    def _advise(self, error: Exception) -> None:
        self.alarm, self.alarm_text = alarm_code(error), str(error)
        log.warning("packml_advice", alarm=self.alarm, message=str(error))

    def _fault(self, error: Exception) -> None:
        self.alarm, self.alarm_text = alarm_code(error), str(error)
        log.error("packml_fault", alarm=self.alarm, error=str(error), state=self.current.name)
        trigger = (
            "abort" if isinstance(error, ABORT_ERRORS) else "suspend" if isinstance(error, SUSPEND_ERRORS) else "hold"
        )
        if self.may_trigger(trigger):
            self.trigger(trigger)
        elif self.may_trigger("abort"):
            self.trigger("abort")
        elif self.may_trigger("still_aborted"):
            self.trigger("still_aborted")

    def _entered(self, _: Any) -> None:
        """After every transition: record it and start the new state's work, never doing it here."""
        state = self.current
        self._leaving.set()
        self._leaving = threading.Event()
        self.history.append(state)
        log.info("packml_state", state=state.name)
        if state == S.UNSUSPENDING:
            self.alarm, self.alarm_text = NO_ALARM, ""  # the line is ready again
        if self.on_state is not None:
            self.on_state(state, self.mode, self.alarm)
        if state in ACTING or state == S.EXECUTE or (state in WAITING and state in self.work):
            self._works.put((state, self.work.get(state), self._leaving))

    def _do(self, state: State, work: Work | None, leaving: threading.Event) -> None:
        try:
            if work is not None:
                work(leaving)
        except EXPECTED_ERRORS as error:
            self.post(Event("fault", {"error": error, "state": state.name}))
            return
        except Exception as error:  # a bug in the work must still leave the state, not hang in it
            log.exception("packml_work_failed", state=state.name)
            self.post(
                Event(
                    "fault", {"error": CellError(f"unexpected failure in {state.name}: {error}"), "state": state.name}
                )
            )
            return
        self.post(Event("execute_done" if state == S.EXECUTE else "state_complete", {"state": state.name}))

    def _mirror(self) -> None:
        self.plc.set_status(state=int(self.current), mode=int(self.mode), alarm=self.alarm)

    def wait_for(self, state: State, timeout_s: float) -> bool:
        """Until the machine is in `state` (for tests and the daemon's shutdown), at most timeout_s."""
        with self._settled:
            return self._settled.wait_for(lambda: self.current == state, timeout=timeout_s)


def feed_from_plc(link: Any, unit: UnitController, stop: threading.Event) -> None:
    """Turn the PLC link's events into the unit's: commands, mode requests, pallet changes, a lost line as
    a fault."""
    while not stop.is_set():
        event = link.next_event(0.1)
        if event is None:
            continue
        if event.kind == "command":
            unit.command(event.detail["command"], event.detail["seq"])
        elif event.kind == "mode_request":
            unit.post(Event("mode", {"mode": event.detail["mode"]}))
        elif event.kind == "pallet":
            unit.post(Event("pallet", event.detail))
        elif event.kind in PLC_EVENTS:
            unit.post(Event("fault", {"error": PLC_EVENTS[event.kind](link.device, event.kind.replace("_", " "))}))
