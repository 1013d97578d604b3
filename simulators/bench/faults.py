"""`wicket-cell bench faults`: the fault matrix, kill -9 at random moments and the long run, on the
digital twin with `wicket-cell run` as the cell.

Matrix: each fault injected during each phase of the cycle (one twin per fault, the phases one after
the other on its pallet); a cell passes when the cell reached the fault's defined PackML state with
its alarm and came back to Execute through the PLC's commands. Each row ends with the pallet
finished: nothing delivered twice, nothing lost off the pallet or touched, every delivery in the journal, no
pick left open, the journal intact. Kills: SIGKILL at random moments, each restart brought back to
Execute from the PLC. Long run: pallets back to back, with the daemon's memory and open files after
each. Runs in a private network namespace (it re-runs itself in one).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from simulators import netns, progress
from simulators.bench.tables import markdown

LOG_FILE = "bench-faults.log"  # on a terminal, where the bench's own log goes (a progress line stands for it)
FAULT_PALLET = "2:s2-small"  # two layers: enough wickets left for every phase of a row (a failed pick is tried again)
FAULT_SEED = 52  # its top layer has 8 wickets the gripper takes beyond the cell's margin (the next ones follow on)


def main(argv: list[str], prog: str) -> int:
    from simulators.harness.faults import FAULTS, PHASES

    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--faults", default=",".join(FAULTS), help="comma-separated (default: all)")
    parser.add_argument("--phases", default=",".join(PHASES), help="comma-separated (default: all)")
    parser.add_argument("--kills", type=int, default=20, help="SIGKILLs at random moments (0: none)")
    parser.add_argument("--pallets", type=int, default=10, help="pallets of the long run (0: none)")
    parser.add_argument("--seed", type=int, default=FAULT_SEED)
    parser.add_argument(
        "--speedup", type=float, default=3.0, help="of the matrix (a grip lasts a tenth of a second at 10)"
    )
    parser.add_argument(
        "--logs", type=Path, help="a folder for the daemon's log of each row, the kills and the long run"
    )
    parser.add_argument("--json", action="store_true")
    progress.add_log_option(parser, f"{LOG_FILE}, in --logs DIR where given")
    args = parser.parse_args(argv)
    faults, phases = args.faults.split(",") if args.faults else [], args.phases.split(",") if args.phases else []
    for name in faults:
        if name not in FAULTS:
            parser.error(f"--faults: no fault {name!r}; expected some of {', '.join(FAULTS)}")
    for phase in phases:
        if phase not in PHASES:
            parser.error(f"--phases: no phase {phase!r}; expected some of {', '.join(PHASES)}")
    rerun = netns.rerun_unless_private(parser, ["bench", "faults", *argv], "the twin")
    if rerun is not None:
        return rerun
    from simulators.harness.faults import run_faults, run_long

    report: dict[str, Any] = {"seed": args.seed, "speedup": args.speedup, "matrix": {}, "kills": None, "long_run": None}
    steps = len(faults) + (1 if args.kills else 0) + args.pallets
    default_log = (args.logs or Path()) / LOG_FILE
    with progress.shown("bench faults", steps, "steps", args.log, default_log, estimate=False):  # rows differ
        for name in faults:
            progress.doing(f"fault {name}")
            outcome = run_faults(
                [(name, phase) for phase in phases if phase in FAULTS[name].phases],
                0,
                args.seed,
                FAULT_PALLET,
                args.speedup,
                keep_log=_log(args.logs, name),
            )
            report["matrix"][name] = outcome.as_dict()
            if not args.json and not progress.on_terminal():  # on a terminal the progress line says how far
                print(
                    f"{name}: "
                    + ", ".join(f"{i.phase} {i.state} {i.alarm}{'' if i.ok else ' (!)'}" for i in outcome.injections)
                    + f"; pallet {outcome.end_state}, "
                    f"{'sound' if outcome.sound else 'NOT SOUND: ' + '; '.join(outcome.problems)}",
                    flush=True,
                )
            progress.advance()
        if args.kills:
            progress.doing(f"kill -9 at {args.kills} moments")
            report["kills"] = run_faults(
                [], args.kills, args.seed, FAULT_PALLET, 10.0, rng_seed=args.seed, keep_log=_log(args.logs, "kills")
            ).as_dict()
            progress.advance()
        if args.pallets:
            report["long_run"] = run_long(
                args.pallets, args.seed, FAULT_PALLET, 10.0, keep_log=_log(args.logs, "long-run")
            ).as_dict()
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print(describe(report, phases))
    return 0


def _log(folder: Path | None, name: str) -> Path | None:
    return None if folder is None else folder.resolve() / f"{name}.log"


def describe(report: dict[str, Any], phases: list[str]) -> str:
    lines = []
    if report["matrix"]:
        rows = []
        for name, outcome in report["matrix"].items():
            by_phase = {i["phase"]: i for i in outcome["injections"]}
            expected = outcome["injections"][0]["expected"] if outcome["injections"] else []
            rows.append(
                [name, " or ".join(f"{state} {alarm}" for state, alarm in expected)]
                + [_cell(by_phase.get(phase)) for phase in phases]
                + [outcome["end_state"], "yes" if outcome["sound"] else "no: " + "; ".join(outcome["problems"])]
            )
        lines += [
            "fault matrix: the state and alarm each injection led to (ok: the defined one, and recovered from the PLC)",
            "",
            markdown(["fault", "defined", *phases, "pallet", "sound"], rows),
            "",
        ]
    kills = report["kills"]
    if kills:
        phases_hit = sorted({str(k["phase"]) for k in kills["kills"]})
        lines += [
            f"kill -9 at {len(kills['kills'])} random moments (phases {', '.join(phases_hit)}; "
            f"{sum(k['held'] for k in kills['kills'])} with a wicket in the gripper): pallet {kills['end_state']}, "
            f"{kills['deliveries']} delivered, {len(kills['delivered_twice'])} twice, journal "
            f"{kills['journal_delivered']} "
            f"delivered, {kills['picks_open']} picks open, integrity {kills['integrity']}: "
            f"{'sound' if kills['sound'] else 'NOT SOUND: ' + '; '.join(kills['problems'])}",
            "",
        ]
    long_run = report["long_run"]
    if long_run:
        lines += [
            "long run: pallets back to back",
            "",
            markdown(
                ["pallet", "end", "delivered", "twice", "wall s", "RSS MB", "open files", "threads"],
                [
                    [
                        str(p["pallet"]),
                        p["end_state"],
                        str(p["delivered"]),
                        str(len(p["delivered_twice"])),
                        f"{p['wall_s']:.0f}",
                        f"{p['rss_mb']:.1f}",
                        str(p["open_files"]),
                        str(p["threads"]),
                    ]
                    for p in long_run["pallets"]
                ],
            ),
            f"journal intact: {long_run['integrity']}; "
            f"{'sound' if long_run['sound'] else 'NOT SOUND: ' + '; '.join(long_run['problems'])}",
        ]
    return "\n".join(lines)


def _cell(injection: dict[str, Any] | None) -> str:
    if injection is None:
        return "-"
    if injection["seen_phase"] is None:
        return f"not reached ({injection['state']})"
    return f"{injection['state']} {injection['alarm']}" + (" ok" if injection["ok"] else " (!)")
