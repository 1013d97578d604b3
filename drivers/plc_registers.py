"""The PLC interface's register map as a PLC programmer imports it: one row per word, and one per bit of a
bit field, each built from the Word beside its field in the contract (drivers/plc_interface.py). So
docs/plc-registers.csv and the map in docs/plc-interface.md say what the code does (a test holds both to it).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, fields
from enum import IntEnum

from drivers.plc_interface import BLOCKS, COUNTER_MODULUS, WORD, Word, address

COLUMNS = (
    "block",
    "name",
    "address_4x",
    "offset_dec",
    "offset_hex",
    "direction",
    "type",
    "units",
    "range",
    "function_code",
    "packtags",
    "description",
)
FIVE_DIGIT_OFFSETS = 9999  # 40001-49999 reach offsets 0-9998; beyond, the six-digit 400001-465536


@dataclass(frozen=True)
class RegisterRow:
    block: str
    name: str
    offset: int  # the 0-based protocol address, as a Modbus request carries it
    direction: str
    data_type: str
    units: str
    value_range: str
    function_code: str
    packtags: str
    description: str

    @property
    def address_4x(self) -> str:
        """The 1-based holding-register reference (4xxxx) PLC tools and manuals use."""
        digits = 4 if self.offset < FIVE_DIGIT_OFFSETS else 5
        return f"4{self.offset + 1:0{digits}d}"

    @property
    def offset_hex(self) -> str:
        return f"0x{self.offset:04X}"

    def values(self) -> tuple[str, ...]:
        """The row in the order of COLUMNS."""
        return (
            self.block,
            self.name,
            self.address_4x,
            str(self.offset),
            self.offset_hex,
            self.direction,
            self.data_type,
            self.units,
            self.value_range,
            self.function_code,
            self.packtags,
            self.description,
        )


def _code_list(codes: type[IntEnum]) -> str:
    """The codes of a word, as a person reads them: '0 None, 1 Reset, ...'."""
    return ", ".join(f"{code.value} {code.name.replace('_', ' ').capitalize()}" for code in codes)


def _value_range(spec: Word) -> str:
    """A word's range as given, else what its codes or its 16 bits allow."""
    if spec.value_range:
        return spec.value_range
    if spec.codes is not None:
        return f"{min(spec.codes)}-{max(spec.codes)}"
    return f"0-{COUNTER_MODULUS - 1}, wraps to 0"


def _description(spec: Word) -> str:
    """A word's meaning, with its codes or the bits it leaves 0, so that one row says all a reader needs."""
    if spec.codes is not None:
        return f"{spec.meaning}; {_code_list(spec.codes)}"
    if spec.bits:
        highest = max(mask.bit_length() for mask, _ in spec.bits)
        return f"{spec.meaning}; bits {highest}-15 are 0"
    return spec.meaning


def register_rows(base: int = 0) -> list[RegisterRow]:
    """Every register of the interface in address order, from `base` (cell.yaml's devices.plc.base) on."""
    last = base + max(block.area + len(fields(block.words)) for block in BLOCKS) - 1
    if base < 0 or last >= COUNTER_MODULUS:
        raise ValueError(f"base {base}: the interface would take offsets {base}-{last}; Modbus has 0-65535")
    rows = []
    for block in BLOCKS:
        for f in fields(block.words):
            spec: Word = f.metadata[WORD]
            offset = base + address(f.name)
            rows.append(
                RegisterRow(
                    block.name,
                    f.name,
                    offset,
                    block.direction,
                    spec.data_type,
                    spec.units,
                    _value_range(spec),
                    block.function_codes,
                    spec.packtags,
                    _description(spec),
                )
            )
            rows += [
                RegisterRow(
                    block.name,
                    f"{f.name}.{mask.bit_length() - 1}",
                    offset,
                    block.direction,
                    "BOOL",
                    "—",
                    "0, 1",
                    block.function_codes,
                    "—",
                    meaning,
                )
                for mask, meaning in spec.bits
            ]
    return rows


def register_csv(base: int = 0) -> str:
    """The register map as CSV, a header row first (docs/plc-registers.csv is this at base 0)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(COLUMNS)
    writer.writerows(row.values() for row in register_rows(base))
    return out.getvalue()


def register_markdown(base: int = 0) -> str:
    """The register map as the Markdown table of docs/plc-interface.md."""
    lines = [
        "| 4xxxx | offset | hex | name | direction | type | units | range | FC | PackTags | meaning |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in register_rows(base):
        cells = (
            row.address_4x,
            str(row.offset),
            row.offset_hex,
            f"`{row.name}`",
            row.direction,
            row.data_type,
            row.units,
            row.value_range,
            row.function_code,
            row.packtags if row.packtags == "—" else f"`{row.packtags}`",
            row.description,
        )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
