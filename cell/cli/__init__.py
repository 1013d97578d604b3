"""The `wicket-cell` command-line dispatcher; the cell's own commands are the modules beside it.

Each subcommand lives in its own module, imported only when that subcommand runs, so that the
controller's commands never load a simulator and `--help` stays fast. A subcommand module offers
`main(argv: list[str], prog: str) -> int`.
"""

from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass
from importlib.metadata import version

EX_CONFIG = 78  # sysexits.h: a configuration error (any other refusal of input exits 2)


@dataclass(frozen=True)
class Subcommand:
    words: tuple[str, ...]
    module: str
    summary: str


SUBCOMMANDS: tuple[Subcommand, ...] = (
    Subcommand(("demo",), "simulators.demo", "the cell controller empties a simulated pallet on the digital twin"),
    Subcommand(
        ("run",), "cell.daemon", "run the cell controller as a service (journal, HTTP status and metrics, systemd)"
    ),
    Subcommand(("status",), "cell.cli.status", "the running cell's state, alarm, counters and last cycle"),
    Subcommand(("journal",), "cell.cli.journal", "query the cell's journal: pallets, picks, alarms, captures, events"),
    Subcommand(
        ("config", "check"), "cell.cli.config", "validate a cell.yaml with its camera, hand-eye and recipe files"
    ),
    Subcommand(
        ("plc", "registers"),
        "cell.cli.plc",
        "the PLC register map (4xxxx, offsets, types, units, PackTags) as CSV or Markdown",
    ),
    Subcommand(("vision", "measure-pin"), "cell.cli.vision", "measure the pins in a close-up image"),
    Subcommand(
        ("vision", "find-wickets"), "cell.cli.vision", "find wickets (marker and both pins) in an overview image"
    ),
    Subcommand(("vision", "annotate"), "cell.cli.vision", "draw what the vision found into a PNG"),
    Subcommand(
        ("recipe", "teach"),
        "cell.cli.recipe",
        "teach a new wicket type (pins in the marker frame) from overview images",
    ),
    Subcommand(("recipe", "check"), "cell.cli.recipe", "find a recipe's wicket in images, as the overview would"),
    Subcommand(
        ("calibrate", "image-distance"),
        "cell.cli.calibrate",
        "the image distance from images along the camera's axis (thesis 4.4)",
    ),
    Subcommand(
        ("calibrate", "camera"),
        "cell.cli.calibrate",
        "camera matrix and distortion from views of a chessboard or ChArUco board",
    ),
    Subcommand(
        ("calibrate", "hand-eye"),
        "cell.cli.calibrate",
        "where the camera sits on the flange, from board views and robot poses",
    ),
    Subcommand(
        ("calibrate", "check"),
        "cell.cli.calibrate",
        "the reference marker seen through the calibrations, as checked at Reset",
    ),
    Subcommand(
        ("optics",), "cell.cli.optics", "lens and light planning: depth of field, field of view, f-number, illuminance"
    ),
    Subcommand(("sim", "ur"), "simulators.ur.cli", "serve a simulated UR controller (RTDE, dashboard, script socket)"),
    Subcommand(("sim", "plc"), "simulators.plc.cli", "serve a simulated line PLC over Modbus TCP"),
    Subcommand(
        ("sim", "axis"), "simulators.axis.cli", "serve a simulated pitch-axis servo drive (CiA 402 over Modbus TCP)"
    ),
    Subcommand(
        ("sim", "camera"), "simulators.camera.cli", "serve a simulated GigE Vision camera (run it in unshare -n)"
    ),
    Subcommand(
        ("sim", "cell"), "simulators.cell.cli", "the digital twin: UR, PLC and GigE camera on one world (in unshare -n)"
    ),
    Subcommand(("sim", "render"), "simulators.scene.cli", "render simulated pallet images with their ground truth"),
    Subcommand(
        ("bench", "accuracy"), "simulators.bench.accuracy", "accuracy of the pin measurement against the thesis"
    ),
    Subcommand(("bench", "vision"), "simulators.bench.speed", "time per overview frame and per close-up"),
    Subcommand(
        ("bench", "robot"), "simulators.bench.robot", "command round trips through ur-rtde against the UR simulator"
    ),
    Subcommand(("bench", "plc"), "simulators.bench.plc", "Modbus TCP round trips against the PLC simulator"),
    Subcommand(
        ("bench", "camera"), "simulators.bench.camera", "trigger-to-numpy latency over GigE Vision (in unshare -n)"
    ),
    Subcommand(
        ("bench", "assignment"),
        "simulators.bench.assignment",
        "pin assignment over many random and adversarial pallets",
    ),
    Subcommand(
        ("bench", "cell"),
        "simulators.bench.cell",
        "the cell controller over 20 seeded pallets on the twin (in unshare -n)",
    ),
    Subcommand(
        ("bench", "image-distance"),
        "simulators.bench.image_distance",
        "image distance from motion against the truth and calibrateCamera",
    ),
    Subcommand(
        ("bench", "realtime"),
        "simulators.bench.realtime",
        "worst gaps of the twin's and the cell's real-time duties, under load (in unshare -n)",
    ),
    Subcommand(
        ("bench", "all"),
        "simulators.bench.all",
        "every bench on its documented seeds, written into docs/benchmarks.md (in unshare -n)",
    ),
    Subcommand(
        ("bench", "faults"),
        "simulators.bench.faults",
        "fault matrix, kill -9 and the long run of the daemon on the twin (in unshare -n)",
    ),
)


def _usage() -> str:
    width = max(len(" ".join(s.words)) for s in SUBCOMMANDS)
    lines = ["usage: wicket-cell COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {' '.join(s.words):<{width}}  {s.summary}" for s in SUBCOMMANDS]
    lines += [
        "",
        "`wicket-cell COMMAND --help` describes one command; `wicket-cell --version` names the version.",
        "Exit status: 0 done, 78 a configuration file invalid (named with its key), 2 any other refusal.",
    ]
    return "\n".join(lines)


def find_subcommand(argv: list[str]) -> tuple[Subcommand, list[str]] | None:
    """The subcommand whose words start `argv` (longest match), and the arguments after them."""
    best: Subcommand | None = None
    for sub in SUBCOMMANDS:
        n = len(sub.words)
        if tuple(argv[:n]) == sub.words and (best is None or n > len(best.words)):
            best = sub
    return None if best is None else (best, argv[len(best.words) :])


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if args[0] == "--version":
        print(f"wicket-cell {version('wicket-cell')}")
        return 0
    found = find_subcommand(args)
    if found is None:
        print(f"wicket-cell: unknown command {' '.join(args[:2])!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    sub, rest = found
    from cell.alarms import EXPECTED_ERRORS
    from cell.logs import configure_logging, priority_prefix
    from vision.errors import ConfigError

    configure_logging()
    module = importlib.import_module(sub.module)
    try:
        return int(module.main(rest, prog="wicket-cell " + " ".join(sub.words)))
    except EXPECTED_ERRORS as exc:
        print(f"{priority_prefix('error')}wicket-cell {' '.join(sub.words)}: {exc}", file=sys.stderr)
        # a file a person must mend: systemd's RestartPreventExitStatus keeps it from restarting in vain
        return EX_CONFIG if isinstance(exc, ConfigError) else 2
    except KeyboardInterrupt:
        return 130
