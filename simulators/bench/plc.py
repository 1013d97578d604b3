"""`wicket-cell bench plc`: Modbus TCP read and write round trips against the PLC simulator.

The PLC's words read, the cell's written, and both (one poll cycle of the driver), with
pymodbus's sync client as the driver uses it. Without --port it starts a simulator of its own.
"""

from __future__ import annotations

import argparse
import json
from contextlib import nullcontext

from pymodbus.client import ModbusTcpClient

from drivers.plc_interface import CELL_AREA, CELL_WORDS, PLC_AREA, PLC_WORDS
from simulators.bench.tables import markdown, timed
from simulators.process import simulator

DEFAULT_PORT = 15502


def measure(host: str, port: int, samples: int) -> list[dict[str, object]]:
    client = ModbusTcpClient(host, port=port, timeout=2, retries=0)
    if not client.connect():
        raise RuntimeError(f"cannot connect to a PLC at {host}:{port}")
    try:

        def read() -> None:
            if client.read_holding_registers(PLC_AREA, count=PLC_WORDS, device_id=1).isError():
                raise RuntimeError("the PLC answered the read with an exception")

        def write() -> None:
            if client.write_registers(CELL_AREA, [0] * CELL_WORDS, device_id=1).isError():
                raise RuntimeError("the PLC answered the write with an exception")

        def cycle() -> None:
            read()
            write()

        return [
            {"request": f"read {PLC_WORDS} PLC words", **timed(read, samples)},
            {"request": f"write {CELL_WORDS} cell words", **timed(write, samples)},
            {"request": "poll cycle (read + write)", **timed(cycle, samples)},
        ]
    finally:
        client.close()


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, help=f"a running PLC (default: start a simulator on port {DEFAULT_PORT})")
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.samples < 1:
        parser.error("--samples must be at least 1")
    port = args.port or DEFAULT_PORT
    own = simulator("plc", "--host", args.host, "--port", str(port), "--control-port", str(port + 1))
    with nullcontext() if args.port else own:
        results = measure(args.host, port, args.samples)
    if args.json:
        print(json.dumps({"host": args.host, "port": port, "results": results}, indent=2))
    else:
        print(
            markdown(
                ["request", "samples", "median ms", "p95 ms"],
                [
                    [str(r["request"]), str(r["samples"]), f"{r['median_ms']:.3f}", f"{r['p95_ms']:.3f}"]
                    for r in results
                ],
            )
        )
    return 0
