"""`wicket-cell sim plc`: a simulated line PLC, a Modbus TCP server the cell is the client of."""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from simulators.lifecycle import serve_until_terminated
from simulators.plc.program import LineSettings, PlcProgram, parse_scenario
from simulators.plc.server import PlcSimulator
from vision.errors import ConfigError

DEFAULT_PORT = 502
DEFAULT_CONTROL_PORT = 5502


def load_scenario(path: str) -> list:
    try:
        entries = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(path, "", f"cannot read the scenario: {error}") from error
    if not isinstance(entries, list):
        raise ConfigError(path, "", "expected a list of steps like {at_s: 1.0, command: Reset}")
    try:
        return parse_scenario(entries, path)
    except (ValueError, KeyError) as error:
        raise ConfigError(path, "", str(error)) from error


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description=(
            "Serve the cell's PLC register image over Modbus TCP (device id 1) and run the line around it: "
            "heartbeat, operator commands, pallets, conveyor, interlocks. A JSON-lines control socket sends "
            "commands and injects faults."
        ),
    )
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    parser.add_argument("--control-port", type=int, default=DEFAULT_CONTROL_PORT)
    parser.add_argument("--base", type=int, default=0, help="address of the first holding register (default 0)")
    parser.add_argument(
        "--scenario", help="YAML list of steps: {at_s: 1.0, command: Reset}, {at_s: 5, pallet: arrive}, ..."
    )
    defaults = LineSettings()
    parser.add_argument("--heartbeat-s", type=float, default=defaults.heartbeat_period_s)
    parser.add_argument("--cell-watchdog-s", type=float, default=defaults.cell_watchdog_s)
    parser.add_argument("--index-time-s", type=float, default=defaults.index_time_s)
    parser.add_argument("--exchange-time-s", type=float, default=defaults.exchange_time_s)
    args = parser.parse_args(argv)
    for name in ("heartbeat_s", "cell_watchdog_s", "index_time_s", "exchange_time_s"):
        if getattr(args, name) <= 0:
            parser.error(f"--{name.replace('_', '-')} must be positive")
    settings = LineSettings(args.heartbeat_s, args.cell_watchdog_s, args.index_time_s, args.exchange_time_s)
    program = PlcProgram(settings, load_scenario(args.scenario) if args.scenario else [])
    simulator = PlcSimulator(args.host, args.port, args.control_port, program, args.base)
    simulator.start()
    serve_until_terminated(
        f"plc simulator ready: Modbus TCP on {args.host}:{args.port} (device 1, base {args.base}), "
        f"control {args.control_port}"
    )
    simulator.close()
    print("plc simulator stopped", flush=True)
    return 0
