"""The PackML unit against the PLC simulator: commands through the handshake, refusals, faults, mirroring.

Each scenario runs twice: over Modbus TCP to the simulator's process, and in-process (the same PLC
program called by the cell's PlcLink in this process, its control requests answered without a socket).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace

import pytest

from cell.alarms import CellError, PalletPulled, alarm_code
from cell.packml import Event, UnitController, feed_from_plc
from drivers.errors import EmergencyStop, ProtectiveStop
from drivers.plc import PlcLink, PlcSettings
from drivers.plc_interface import Mode, State
from simulators.control import DirectControl, SimulatorControl
from simulators.plc.inprocess import ProgramClient
from simulators.plc.program import LineSettings, PlcProgram
from simulators.plc.server import PlcControl
from simulators.process import wait_until
from tests.sims import plc_simulator


class Cycles:
    """Execute work that runs `count` cycles, or fails with `error` on its first cycle."""

    def __init__(self) -> None:
        self.count = 1
        self.error: Exception | None = None
        self.started = threading.Event()

    def __call__(self, leaving: threading.Event) -> None:
        self.started.set()
        if self.error is not None:
            error, self.error = self.error, None
            raise error
        for _ in range(self.count):
            if leaving.wait(0.05):
                return


@contextmanager
def in_process(cell_watchdog_s: float) -> Iterator[tuple[PlcLink, SimulatorControl]]:
    program = PlcProgram(LineSettings(cell_watchdog_s=cell_watchdog_s))
    program.start()
    try:
        yield PlcLink(SETTINGS, client=ProgramClient(program)), DirectControl(PlcControl(program).handle)
    finally:
        program.close()


@contextmanager
def over_modbus(cell_watchdog_s: float) -> Iterator[tuple[PlcLink, SimulatorControl]]:
    with plc_simulator("--cell-watchdog-s", str(cell_watchdog_s)) as (port, sim):
        yield PlcLink(replace(SETTINGS, port=port)), sim


SETTINGS = PlcSettings("127.0.0.1", 0, heartbeat_timeout_s=1.0, backoff_s=0.05)


@pytest.fixture(params=[over_modbus, in_process], ids=["modbus", "in-process"])
def unit(request):
    with request.param(1.0) as (link, sim):
        link.start()
        wait_until(lambda: link.connected, what="the PLC link")  # commands before it are history
        cycles = Cycles()
        controller = UnitController(link, {State.EXECUTE: cycles})
        controller.launch()
        stop = threading.Event()
        feeder = threading.Thread(target=feed_from_plc, args=(link, controller, stop), daemon=True)
        feeder.start()
        yield controller, sim, cycles
        stop.set()
        feeder.join(timeout=2)
        controller.close()
        link.close()


def command(sim, name: str) -> int:
    return sim.request("command", name=name)["command_seq"]


def answered(sim, seq: int, result: int) -> bool:
    cell = sim.state()["cell"]
    return cell["command_ack_seq"] == seq and cell["command_result"] == result


def test_reset_start_runs_to_complete_and_every_state_reaches_the_plc(unit) -> None:
    controller, sim, cycles = unit
    seq = command(sim, "Reset")
    wait_until(lambda: answered(sim, seq, 0))
    assert controller.wait_for(State.IDLE, 3.0)
    wait_until(lambda: sim.state()["cell"]["state"] == State.IDLE)
    cycles.count = 3
    seq = command(sim, "Start")
    wait_until(lambda: answered(sim, seq, 0))
    assert controller.wait_for(State.COMPLETE, 5.0)
    assert (
        controller.history[-5:]
        == [State.RESETTING, State.IDLE, State.STARTING, State.EXECUTE, State.COMPLETING, State.COMPLETE][-5:]
    )
    wait_until(
        lambda: sim.state()["cell"]["state"] == State.COMPLETE and sim.state()["cell"]["mode"] == Mode.PRODUCTION
    )


def test_a_command_not_allowed_in_the_state_is_refused_with_result_1(unit) -> None:
    controller, sim, _ = unit
    seq = command(sim, "Start")  # Stopped: Start needs Idle
    wait_until(lambda: answered(sim, seq, 1))
    assert controller.current == State.STOPPED
    seq = command(sim, "Unhold")
    wait_until(lambda: answered(sim, seq, 1))


def test_a_protective_stop_in_execute_holds_with_its_alarm_until_unhold(unit) -> None:
    controller, sim, cycles = unit
    command(sim, "Reset")
    assert controller.wait_for(State.IDLE, 3.0)
    cycles.count = 200
    cycles.error = ProtectiveStop("UR", "protective stop")
    command(sim, "Start")
    assert controller.wait_for(State.HELD, 3.0)
    wait_until(
        lambda: (
            sim.state()["cell"]["alarm"] == alarm_code(ProtectiveStop) and sim.state()["cell"]["state"] == State.HELD
        )
    )
    seq = command(sim, "Unhold")
    wait_until(lambda: answered(sim, seq, 0))
    assert controller.wait_for(State.EXECUTE, 3.0)
    seq = command(sim, "Stop")
    wait_until(lambda: answered(sim, seq, 0))
    assert controller.wait_for(State.STOPPED, 3.0)


def test_an_emergency_stop_aborts_and_clear_brings_the_unit_to_stopped(unit) -> None:
    controller, sim, cycles = unit
    command(sim, "Reset")
    assert controller.wait_for(State.IDLE, 3.0)
    cycles.error = EmergencyStop("UR", "e-stop")
    command(sim, "Start")
    assert controller.wait_for(State.ABORTED, 3.0)
    wait_until(lambda: sim.state()["cell"]["alarm"] == alarm_code(EmergencyStop))
    seq = command(sim, "Reset")  # Aborted takes Clear, not Reset
    wait_until(lambda: answered(sim, seq, 1))
    command(sim, "Clear")
    assert controller.wait_for(State.STOPPED, 3.0)
    wait_until(lambda: sim.state()["cell"]["alarm"] == 0)


def test_a_lost_plc_heartbeat_aborts(unit) -> None:
    controller, sim, _ = unit
    command(sim, "Reset")
    assert controller.wait_for(State.IDLE, 3.0)
    sim.fault("frozen_heartbeat")
    assert controller.wait_for(State.ABORTED, 5.0)
    assert controller.alarm == 48


def test_modes_change_only_in_a_resting_state(unit) -> None:
    controller, sim, cycles = unit
    sim.request("mode", name="Maintenance")
    wait_until(lambda: controller.mode == Mode.MAINTENANCE and sim.state()["cell"]["mode"] == Mode.MAINTENANCE)
    command(sim, "Reset")
    assert controller.wait_for(State.IDLE, 3.0)
    cycles.count = 200
    command(sim, "Start")
    assert controller.wait_for(State.EXECUTE, 3.0)
    controller.post(Event("mode", {"mode": int(Mode.MANUAL)}))
    seq = command(sim, "Reset")  # refused in Execute; its answer comes after the mode request was handled
    wait_until(lambda: answered(sim, seq, 1))
    assert controller.mode == Mode.MAINTENANCE  # not while executing


def test_a_pallet_change_reaches_the_unit_in_any_state_and_one_it_is_told_breaks_the_interlock_holds() -> None:
    changes: list[tuple[bool, int]] = []

    def on_pallet(present: bool, seq: int) -> CellError | None:
        changes.append((present, seq))
        return None if present else PalletPulled("the pallet went under the tool")

    with in_process(1.0) as (link, sim):
        link.start()
        wait_until(lambda: link.connected, what="the PLC link")
        cycles = Cycles()
        controller = UnitController(link, {State.EXECUTE: cycles}, on_pallet=on_pallet)
        controller.launch()
        stop = threading.Event()
        feeder = threading.Thread(target=feed_from_plc, args=(link, controller, stop), daemon=True)
        feeder.start()
        try:
            sim.request("pallet", action="pull")  # Stopped: nothing moves, the alarm is shown all the same
            wait_until(lambda: controller.alarm == alarm_code(PalletPulled))
            assert controller.current == State.STOPPED and changes == [(False, 1)]
            command(sim, "Reset")
            assert controller.wait_for(State.IDLE, 3.0) and controller.alarm == 0
            sim.request("preset", name="pallet_present", value=1)
            cycles.count = 200
            command(sim, "Start")
            assert controller.wait_for(State.EXECUTE, 3.0)
            sim.request("pallet", action="pull")
            assert controller.wait_for(State.HELD, 3.0)
            assert controller.alarm == alarm_code(PalletPulled) == 63
            assert changes == [(False, 1), (True, 1), (False, 1)]
        finally:
            stop.set()
            feeder.join(timeout=2)
            controller.close()
            link.close()
