"""The register map a PLC programmer imports: built from the contract, committed as docs/plc-registers.csv and
shown in docs/plc-interface.md, and naming the requests the cell's driver really makes."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
import threading
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import pytest

from cell.alarms import ALARM_CODES
from drivers.plc import PlcLink, PlcSettings
from drivers.plc_interface import BLOCKS, CELL_AREA, CELL_WORDS, PLC_AREA, PLC_WORDS, CellWords, PlcWords, address
from drivers.plc_registers import register_csv, register_markdown, register_rows
from simulators.process import wait_until
from tests.sims import ROOT

COMMITTED_CSV = ROOT / "docs" / "plc-registers.csv"
INTERFACE_PAGE = ROOT / "docs" / "plc-interface.md"
REGENERATE = "regenerate it: wicket-cell plc registers -o docs/plc-registers.csv"


def committed_rows() -> list[dict[str, str]]:
    with COMMITTED_CSV.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_the_committed_csv_is_what_the_contract_gives_now() -> None:
    assert COMMITTED_CSV.read_text(encoding="utf-8") == register_csv(), REGENERATE


def test_the_interface_page_shows_the_map_the_contract_gives_now() -> None:
    assert register_markdown() in INTERFACE_PAGE.read_text(encoding="utf-8"), (
        "docs/plc-interface.md: paste the output of `wicket-cell plc registers --markdown` as its register map"
    )


def test_the_interface_page_lists_every_alarm_code_and_no_other() -> None:
    page = INTERFACE_PAGE.read_text(encoding="utf-8")
    table = page[page.index("## Alarm table") : page.index("## The simulator")]
    listed = sorted((int(code), name) for code, name in re.findall(r"^\| (\d+) \| (\w+) \|", table, re.M))
    assert listed == sorted((code, error.__name__) for error, code in ALARM_CODES.items())


@pytest.mark.parametrize("block", [PlcWords, CellWords])
def test_every_word_is_in_the_csv_at_the_address_the_contract_gives(block: type) -> None:
    rows = {row["name"]: row for row in committed_rows()}
    direction = "PLC->cell" if block is PlcWords else "cell->PLC"
    for f in fields(block):
        row = rows[f.name]
        offset = address(f.name)
        assert (row["offset_dec"], row["offset_hex"], row["address_4x"], row["direction"]) == (
            str(offset),
            f"0x{offset:04X}",
            str(40001 + offset),
            direction,
        ), f.name


def test_a_bit_field_has_a_row_per_bit_on_its_word() -> None:
    rows = {row["name"]: row for row in committed_rows()}
    zones = address("zones")
    for bit in (0, 1):
        assert rows[f"zones.{bit}"]["offset_dec"] == str(zones) and rows[f"zones.{bit}"]["type"] == "BOOL"
    assert "zones.2" not in rows and "bits 2-15 are 0" in rows["zones"]["description"]


def test_a_base_moves_every_register_and_far_ones_take_six_digits() -> None:
    moved = register_rows(9990)
    assert [row.offset for row in moved] == [9990 + row.offset for row in register_rows()]
    first, last = moved[0], moved[-1]
    assert (first.name, first.address_4x, first.offset_hex) == ("plc_heartbeat", "49991", "0x2706")
    assert (last.name, last.address_4x, last.offset_hex) == ("wickets_left", "410104", "0x2777")


def test_a_base_the_interface_does_not_fit_above_is_refused() -> None:
    with pytest.raises(ValueError, match="offsets 65500-65613"):
        register_rows(65500)


def test_the_command_writes_the_map_at_a_base_and_refuses_a_bad_one(tmp_path: Path) -> None:
    out = tmp_path / "registers.csv"
    command = [sys.executable, "-m", "cell.cli", "plc", "registers"]
    done = subprocess.run([*command, "--base", "16", "-o", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert out.read_text(encoding="utf-8") == register_csv(16)
    refused = subprocess.run([*command, "--base", "65500"], cwd=ROOT, capture_output=True, text=True)
    assert refused.returncode == 2 and "--base" in refused.stderr and "65500" in refused.stderr


@dataclass
class Answer:
    registers: list[int]

    def isError(self) -> bool:  # noqa: N802 (pymodbus's name)
        return False


class RecordingClient:
    """A PLC that answers every request with zeros and notes it as (function code, offset, count)."""

    def __init__(self) -> None:
        self.requests: list[tuple[int, int, int]] = []
        self.lock = threading.Lock()

    def connect(self) -> bool:
        return True

    def close(self) -> None: ...

    def read_holding_registers(self, address: int, *, count: int = 1, device_id: int = 1) -> Any:
        with self.lock:
            self.requests.append((3, address, count))
        return Answer([0] * count)

    def write_registers(self, address: int, values: Any, *, device_id: int = 1) -> Any:
        with self.lock:
            self.requests.append((16, address, len(values)))
        return Answer([])


def test_the_driver_makes_the_requests_the_map_names() -> None:
    base = 7
    client = RecordingClient()
    link = PlcLink(PlcSettings("recorded", base=base), client)
    link.start()
    try:
        wait_until(lambda: link.cycles >= 3, 30, "three poll cycles")
    finally:
        link.close()
    with client.lock:
        requests = list(client.requests)
    plc_read, cell_read = (3, base + PLC_AREA, PLC_WORDS), (3, base + CELL_AREA, CELL_WORDS)
    cell_write = (16, base + CELL_AREA, CELL_WORDS)
    # at connect: the PLC's words, then the cell's own back (its counters); then each cycle a read and a write
    assert requests[:2] == [plc_read, cell_read]
    assert requests[2:8] == [plc_read, cell_write] * 3
    made = {(offset - base, f"FC{code}") for code, offset, _ in requests}
    named = {(block.area, code) for block in BLOCKS for code in re.findall(r"FC\d+", block.function_codes)}
    assert made == named
