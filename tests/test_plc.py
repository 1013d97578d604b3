"""The PLC driver (pymodbus client) against the PLC simulator in its own process: handshake, watchdogs, faults."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from pymodbus.client import ModbusTcpClient

from drivers.plc import PlcEvent, PlcLink, PlcSettings
from drivers.plc_interface import ZONE_CONVEYOR_CLEAR, ZONE_PALLET_CLEAR, CommandResult
from simulators.process import wait_until
from tests.sims import ROOT, plc_simulator

FAST_LINE = ("--heartbeat-s", "0.1", "--cell-watchdog-s", "0.6", "--index-time-s", "0.3", "--exchange-time-s", "0.3")


def expect(link: PlcLink, kind: str, timeout_s: float = 3.0) -> PlcEvent:
    """The next event of this kind (others before it are passed over), within the timeout."""
    seen = []
    while (event := link.next_event(timeout_s)) is not None:
        if event.kind == kind:
            return event
        seen.append(event.kind)
    raise AssertionError(f"no {kind} event within {timeout_s} s; saw {seen}")


@pytest.fixture
def line():
    with plc_simulator(*FAST_LINE) as (port, sim):
        link = PlcLink(PlcSettings("127.0.0.1", port, heartbeat_timeout_s=0.6, backoff_s=0.05, backoff_max_s=0.2))
        link.start()
        expect(link, "connected")
        yield link, sim
        link.close()


def test_command_handshake_accepted_and_refused(line) -> None:
    link, sim = line
    seq = sim.request("command", name="Reset")["command_seq"]
    event = expect(link, "command")
    assert event.detail == {"command": "RESET", "seq": seq}
    link.acknowledge(seq, CommandResult.ACCEPTED)
    wait_until(lambda: sim.state()["cell"]["command_ack_seq"] == seq and sim.state()["cell"]["command_result"] == 0)
    seq = sim.request("command", name="Unhold")["command_seq"]
    assert expect(link, "command").detail["command"] == "UNHOLD"
    link.acknowledge(seq, CommandResult.REFUSED)
    wait_until(lambda: sim.state()["cell"] == {**sim.state()["cell"], "command_ack_seq": seq, "command_result": 1})


def test_an_unknown_command_is_answered_by_the_driver(line) -> None:
    link, sim = line
    seq = sim.request("command", name="42")["command_seq"]
    assert expect(link, "unknown_command").detail == {"command": 42, "seq": seq}
    wait_until(lambda: sim.state()["cell"]["command_ack_seq"] == seq and sim.state()["cell"]["command_result"] == 2)


def test_counters_wrap_at_65536(line) -> None:
    link, sim = line
    sim.request("preset", name="command_seq", value=65535)
    wait_until(lambda: link.plc is not None and link.plc.command_seq == 65535)
    seq = sim.request("command", name="Start")["command_seq"]
    assert seq == 0 and expect(link, "command").detail == {"command": "START", "seq": 0}
    link.set_status(zones=ZONE_CONVEYOR_CLEAR | ZONE_PALLET_CLEAR, placed_seq=65535)  # 0 -> 65535 moved too
    assert expect(link, "conveyor").detail == {"ready": False}
    assert expect(link, "conveyor").detail == {"ready": True}
    delivered = sim.state()["delivered"]
    link.wicket_placed()  # 65535 -> 0: still one more wicket for the PLC
    assert expect(link, "conveyor").detail == {"ready": False}
    assert expect(link, "conveyor").detail == {"ready": True}
    assert sim.state()["cell"]["placed_seq"] == 0 and sim.state()["delivered"] == delivered + 1


def test_the_conveyor_indexes_only_while_the_robot_is_clear(line) -> None:
    link, sim = line
    link.set_status(zones=0)
    link.wicket_placed()
    assert expect(link, "conveyor").detail == {"ready": False}
    wait_until(lambda: any("conveyor index waits" in a for a in sim.state()["alarms"]), what="the interlock alarm")
    assert sim.state()["plc"]["conveyor_ready"] == 0 and sim.state()["delivered"] == 0
    link.set_status(zones=ZONE_CONVEYOR_CLEAR)
    assert expect(link, "conveyor").detail == {"ready": True}
    assert sim.state()["delivered"] == 1 and not sim.state()["alarms"]


def test_a_cell_started_again_counts_on_from_what_the_plc_holds_and_is_no_placement(line) -> None:
    link, sim = line
    link.set_status(zones=ZONE_CONVEYOR_CLEAR | ZONE_PALLET_CLEAR)
    for _ in range(2):
        link.wicket_placed()
        wait_until(
            lambda: sim.state()["plc"]["conveyor_ready"] == 1 and sim.state()["delivered"] == link.cell.placed_seq
        )
    link.close()
    again = PlcLink(PlcSettings("127.0.0.1", link.settings.port, heartbeat_timeout_s=0.6, backoff_s=0.05))
    again.start()
    try:
        expect(again, "connected")
        assert (again.cell.placed_seq, again.cell.wickets_placed) == (2, 2)
        wait_until(lambda: again.cycles >= 5)  # its words written several times over
        assert sim.state()["delivered"] == 2 and sim.state()["plc"]["conveyor_ready"] == 1  # no index for the restart
    finally:
        again.close()


def test_a_pallet_is_exchanged_only_while_the_pallet_zone_is_clear(line) -> None:
    link, sim = line
    link.set_status(zones=ZONE_CONVEYOR_CLEAR)
    sim.request("pallet", action="arrive")
    wait_until(lambda: any("pallet exchange waits" in a for a in sim.state()["alarms"]))
    assert link.plc.pallet_present == 1 and link.plc.pallet_seq == 1
    link.set_status(zones=ZONE_CONVEYOR_CLEAR | ZONE_PALLET_CLEAR)
    assert expect(link, "pallet").detail == {"present": False, "seq": 1}
    assert expect(link, "pallet").detail == {"present": True, "seq": 2}


def test_two_pallet_exchanges_asked_for_at_once_are_made_one_after_the_other(line) -> None:
    link, sim = line
    link.set_status(zones=ZONE_CONVEYOR_CLEAR | ZONE_PALLET_CLEAR)
    sim.request("pallet", action="arrive")
    sim.request("pallet", action="arrive")
    seen = [expect(link, "pallet", timeout_s=10.0).detail]
    while seen[-1] != {"present": True, "seq": 3}:
        seen.append(expect(link, "pallet", timeout_s=10.0).detail)
    assert seen[0] == {"present": False, "seq": 1}
    assert sorted({e["seq"] for e in seen}) == [1, 2, 3]  # pallet 2 stood in place before pallet 3 came


def test_a_pallet_pulled_out_goes_at_once_whatever_the_zone_bits_say(line) -> None:
    link, sim = line
    link.set_status(zones=ZONE_CONVEYOR_CLEAR)  # the robot in the pallet zone
    sim.request("pallet", action="pull")
    assert expect(link, "pallet").detail == {"present": False, "seq": 1}
    sim.request("pallet", action="arrive")  # the line's next pallet waits for the robot to leave, as ever
    wait_until(lambda: any("pallet exchange waits" in a for a in sim.state()["alarms"]))
    assert link.plc.pallet_present == 0


def test_watchdogs_both_ways(line) -> None:
    link, sim = line
    wait_until(lambda: sim.state()["cell"]["cell_heartbeat"] > 5, what="the cell heartbeat")
    assert not sim.state()["alarms"]
    seen = sim.state()["cell_heartbeat"]  # the PLC counts the beats it saw and the longest wait between two
    assert seen["beats"] > 2 and seen["gap_max_s"] > 0
    assert link.connected and link.heartbeat_age_s() < link.settings.heartbeat_timeout_s
    sim.fault("frozen_heartbeat")
    assert expect(link, "heartbeat_lost").detail["age_s"] >= 0.6
    assert link.heartbeat_age_s() > link.settings.heartbeat_timeout_s
    sim.fault("clear")
    expect(link, "heartbeat_restored")
    assert link.heartbeat_age_s() < link.settings.heartbeat_timeout_s
    link.close()  # the cell stops: the PLC's own watchdog raises its alarm
    wait_until(lambda: "cell heartbeat lost" in sim.state()["alarms"], what="the PLC's watchdog")
    link = PlcLink(link.settings)  # a cell back after that silence: the wait shows
    link.start()
    beats = sim.state()["cell_heartbeat"]["beats"]
    wait_until(lambda: sim.state()["cell_heartbeat"]["beats"] > beats, what="the cell heartbeat again")
    assert sim.state()["cell_heartbeat"]["gap_max_s"] > 0.6  # the PLC's cell watchdog (0.6 s here) expired in it
    link.close()


@pytest.mark.parametrize(
    "fault, fields, reason",
    [("silent", {}, "No response"), ("late", {"seconds": 1.0}, "No response"), ("drop", {}, "")],
)
def test_a_lost_answer_or_connection_is_an_event_and_the_link_recovers(line, fault, fields, reason) -> None:
    link, sim = line
    sim.fault(fault, **fields)
    assert reason in expect(link, "connection_lost").detail["reason"]
    sim.fault("clear")
    expect(link, "connected", timeout_s=5.0)
    seq = sim.request("command", name="Stop")["command_seq"]
    assert expect(link, "command").detail == {"command": "STOP", "seq": seq}


def test_an_answer_with_a_wrong_transaction_id_ends_the_connection_and_the_link_recovers(line) -> None:
    link, sim = line
    sim.fault("wrong_transaction_id", count=1)
    # pymodbus discards the answer that is not its request's; the request then times out
    assert "No response" in expect(link, "connection_lost").detail["reason"]
    expect(link, "connected")


def test_exception_responses_are_events_and_the_connection_stays(line) -> None:
    link, sim = line
    sim.fault("exceptions", count=3)
    for _ in range(3):
        assert "exception response, code 4" in expect(link, "request_failed").detail["reason"]
    cycles = link.cycles
    wait_until(lambda: link.cycles > cycles + 3, what="clean cycles again")
    assert link.connected


def test_the_plc_refuses_writes_to_its_own_words() -> None:
    with plc_simulator() as (port, sim):
        client = ModbusTcpClient("127.0.0.1", port=port, timeout=2, retries=0)
        assert client.connect()
        try:
            assert client.write_registers(0, [7], device_id=1).isError()  # plc_heartbeat is the PLC's
            assert not client.write_registers(105, [31], device_id=1).isError()  # alarm is the cell's
            assert sim.state()["cell"]["alarm"] == 31
        finally:
            client.close()


def test_a_scenario_file_drives_the_line(tmp_path) -> None:
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("- {at_s: 0.3, command: Reset}\n- {at_s: 0.5, mode: Maintenance}\n- {at_s: 0.6, recipe: 3}\n")
    with plc_simulator("--scenario", str(scenario)) as (port, _):
        link = PlcLink(PlcSettings("127.0.0.1", port))
        link.start()
        try:
            assert expect(link, "command").detail["command"] == "RESET"
            assert expect(link, "mode_request").detail == {"mode": 2}
            assert expect(link, "recipe_request").detail == {"recipe": 3}
        finally:
            link.close()


def test_a_bad_scenario_is_refused_with_the_file_and_the_step(tmp_path) -> None:
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("- {at_s: 1, command: Reset}\n- {command: Start}\n")
    result = subprocess.run(
        [sys.executable, "-m", "cell.cli", "sim", "plc", "--port", "15099", "--scenario", str(scenario)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 78  # a scenario file is the simulator's configuration
    assert "bad.yaml" in result.stderr and "step 1" in result.stderr


def test_poll_rates_below_10_hz_are_refused() -> None:
    with pytest.raises(ValueError, match="10 Hz"):
        PlcSettings("127.0.0.1", poll_hz=5.0)


def test_bench_plc_reports_round_trips() -> None:
    with plc_simulator() as (port, _):
        result = subprocess.run(
            [sys.executable, "-m", "cell.cli", "bench", "plc", "--port", str(port), "--samples", "20", "--json"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)["results"]
    assert [r["request"] for r in rows] == ["read 9 PLC words", "write 14 cell words", "poll cycle (read + write)"]
    assert all(r["samples"] == 20 and 0 < r["median_ms"] <= r["p95_ms"] for r in rows)
