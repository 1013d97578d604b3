"""`wicket-cell demo`: the cell controller empties a simulated pallet on the digital twin.

The twin (UR, PLC and GigE camera simulators on one world) and the controller run in a private
network namespace; the PLC's operator sends Reset and Start; the controller works until Complete.
Then the line asks for a wicket type the pallets do not hold and brings the next one: the cell
rejects it.
The summary says what the twin judged, not what the cell believed; the report folder holds the
annotated captures, the plots and the log (on a terminal, a progress line stands for it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from simulators import netns, progress

LOG_FILE = "demo.log"  # in the report folder: the log the terminal's progress line stands for


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--pallet", default="1:s2-small", help="LAYERS or LAYERS:RECIPE[,RECIPE...] (as sim cell)")
    parser.add_argument(
        "--speedup", type=float, default=10.0, help="simulated motion runs this much faster than real time"
    )
    parser.add_argument("--timeout-s", type=float, default=1800.0)
    parser.add_argument(
        "--report", type=Path, default=Path("demo-report"), help="folder for the report (default: %(default)s)"
    )
    args = parser.parse_args(argv)
    rerun = netns.rerun_unless_private(parser, ["demo", *argv], "the twin")
    if rerun is not None:
        return rerun
    from cell.images import ImageFolder
    from simulators.harness.report import CaptureFolder, summary, write_report
    from simulators.harness.run import run_pallet

    print(f"digital twin: pallet {args.pallet}, seed {args.seed}, motion {args.speedup:g}x real time", flush=True)
    left = ImageFolder(args.report / "left")  # each left wicket's last capture, as the cell saves it
    log = args.report / LOG_FILE
    with progress.shown("demo", 1, "pallets", log, default_log=log):
        run = run_pallet(
            args.seed,
            args.pallet,
            args.speedup,
            args.timeout_s,
            keep=CaptureFolder(args.report / "captures"),
            images=left,
            next_asking_for=_another_type(args.pallet),
        )
    print("\n" + summary(run))
    write_report(run, args.report)
    print(
        f"report: {args.report.resolve()}/ (summary.txt, results.json, captures/, left/, grip-errors.png, "
        f"cycle-times.png, pallet-map.png, {LOG_FILE})"
    )
    return 0 if run.end_state == "COMPLETE" else 1


def _another_type(pallet: str) -> int | None:
    """A shipped recipe's number that none of the pallet's wickets has: the next pallet, of the same types,
    is one the line asks the wrong type of, and the cell must reject it."""
    from simulators.cell.cli import pallet_spec
    from vision.config import SHIPPED_RECIPES, load_recipes

    shipped = list(load_recipes(SHIPPED_RECIPES).recipes)
    on_pallet, _ = pallet_spec(pallet, shipped, 1)
    return next((r.number for r in shipped if r not in on_pallet and r.number is not None), None)
