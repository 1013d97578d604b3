"""`wicket-cell plc registers`: the PLC register map, built from the interface's contract, as CSV or as the
Markdown table of docs/plc-interface.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drivers.plc_registers import register_csv, register_markdown, register_rows


def _base(text: str) -> int:
    """A base address the whole interface fits above (cell.yaml's devices.plc.base)."""
    try:
        base = int(text, 0)
        register_rows(base)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a base address from which the interface fits: {error}") from error
    return base


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    form = parser.add_mutually_exclusive_group()
    form.add_argument("--csv", action="store_true", help="CSV, one row per register (the default)")
    form.add_argument("--markdown", action="store_true", help="the Markdown table of docs/plc-interface.md")
    parser.add_argument(
        "--base",
        type=_base,
        default=0,
        help="the offset of the interface's first register, cell.yaml's devices.plc.base (default 0)",
    )
    parser.add_argument("-o", "--output", type=Path, help="write it to this file rather than to stdout")
    args = parser.parse_args(argv)
    text = register_markdown(args.base) if args.markdown else register_csv(args.base)
    if args.output is None:
        sys.stdout.write(text)
    else:
        args.output.write_text(text, encoding="utf-8")
    return 0
