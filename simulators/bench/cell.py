"""`wicket-cell bench cell`: the cell controller on the digital twin over many seeded pallets.

Each pallet is a fresh twin, worked from Reset and Start (sent through the PLC simulator) to its end
state. The twin judges: which wickets a gripper pose can take at all, which were delivered, which
grips held one pin only. Targets (issue 5): 100 % of the takeable wickets delivered, 0 wrong-pin
grips (one pin, or a wicket other than the one measured), no touch and no zone bit that lied, <= 4
captures per delivered wicket, <= 12 s from one release to the next with the UR10e. The twin draws
its commissioning errors from each seed (`--ideal`: none). It exits 1 when a touch or a zone lie
was seen. Runs in a private network namespace (it re-runs itself in one).
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cell.overview import PIN_NOT_FOUND
from cell.pick import FUTILE_PUSH, PUSH_INTO_WALL, PUSH_OUT_OF_REACH, TOUCHES_WALL, UNTAKEABLE
from cell.release import WOULD_NOT_HANG
from cell.results import DELIVERED, OutcomeKind
from cell.straighten import TOO_STEEP
from simulators import netns, progress
from simulators.bench.tables import markdown
from vision.config import SHIPPED_RECIPES

if TYPE_CHECKING:
    from simulators.harness.run import PalletRun

LOG_FILE = "bench-cell.log"  # on a terminal, where the log goes (a progress line stands for it)
DEFAULT_SEEDS = "1000-1019"  # kept out of the tests' seeds (tests/test_bench_seeds.py)
# What a left wicket's reason names, in the cell's own words for it: where the work on the remedies
# stands. A reason may name several (one per pin).
LEFT_CAUSES = {
    "a push out of the arm's reach": PUSH_OUT_OF_REACH,
    "a push into a wall": PUSH_INTO_WALL,
    "a pin steeper than a push may take": TOO_STEEP,
    "a push that would mend nothing (the other pin too steep or blocked)": FUTILE_PUSH,
    "the tool would touch a wall": TOUCHES_WALL,
    "pins still apart after their pushes": f"{UNTAKEABLE} after",
    "a pin not found": PIN_NOT_FOUND,
    "it would not hang on the conveyor": WOULD_NOT_HANG,
}


def seeds(spec: str) -> list[int]:
    first, _, last = spec.partition("-")
    if not first.isdigit() or (last and not last.isdigit()):
        raise argparse.ArgumentTypeError(f"{spec!r}: expected N or N-M")
    return list(range(int(first), int(last or first) + 1))


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=seeds, default=seeds(DEFAULT_SEEDS), help=f"N or N-M (default {DEFAULT_SEEDS})")
    parser.add_argument(
        "--pallet",
        default="1",
        help="LAYERS or LAYERS:RECIPE[,RECIPE...] (as sim cell; default: one layer, any recipe)",
    )
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--timeout-s", type=float, default=1800.0, help="per pallet")
    parser.add_argument("--ideal", action="store_true", help="the twin without commissioning errors")
    parser.add_argument("--config", type=Path, default=None, help="the cell's cell.yaml (default: the twin's)")
    parser.add_argument(
        "--fixed-fingers",
        action="store_true",
        help="a gripper without its pitch axis, the fingers set for each type (sim cell --fixed-fingers; the "
        "twin's cell.yaml without devices.pitch_axis): what the axis is measured against. --config names a "
        "gripper of its own",
    )
    parser.add_argument(
        "--no-straightening",
        action="store_true",
        help="leaning pins left as they lean (the twin's cell.yaml with straightening.enabled false): what "
        "straightening is measured against (docs/straightening.md)",
    )
    parser.add_argument(
        "--types",
        type=Path,
        default=SHIPPED_RECIPES,
        metavar="DIR",
        help="the wicket types the twin's pallets are made of (its truth, as recipe YAMLs; default: the shipped "
        "recipes, new-types/ holds others)",
    )
    parser.add_argument(
        "--recipes",
        type=Path,
        metavar="DIR",
        help="the cell's recipes instead of cell.yaml's (the twin's cell.yaml; --config names its own): a taught "
        "recipe against a hand-written one",
    )
    parser.add_argument("--json", action="store_true")
    progress.add_log_option(parser, LOG_FILE)
    args = parser.parse_args(argv)
    rerun = netns.rerun_unless_private(parser, ["bench", "cell", *argv], "the twin")
    if rerun is not None:
        return rerun
    with progress.shown("bench cell", len(args.seeds), "pallets", args.log, Path(LOG_FILE)):
        report = run_bench(
            args.seeds,
            args.pallet,
            args.speedup,
            args.timeout_s,
            args.ideal,
            args.config,
            not args.json and not progress.on_terminal(),  # on a terminal the progress line says as much
            args.fixed_fingers,
            args.no_straightening,
            args.types,
            args.recipes,
        )
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print()
        print(tables(report))
    return 0 if report["totals"]["sound"] else 1


def run_bench(
    seed_list: list[int],
    pallet: str,
    speedup: float,
    timeout_s: float,
    ideal: bool,
    config: Path | None = None,
    each_seed: bool = True,
    fixed_fingers: bool = False,
    no_straightening: bool = False,
    types: Path = SHIPPED_RECIPES,
    recipes: Path | None = None,
) -> dict:
    """Every pallet worked on a fresh twin, its pallets made of the wicket `types`, what the twin judged per
    pallet and in total (`each_seed`: a line on stdout as each pallet ends); `recipes`: the cell's, instead of
    the twin's cell.yaml's."""
    from cell.config import load_cell
    from simulators.harness.run import TWIN_CONFIG, run_pallet, twin_variant

    rows = []
    folder = Path(tempfile.mkdtemp())
    try:
        variant = fixed_fingers or no_straightening or recipes is not None
        cell_yaml = config or (
            twin_variant(folder, fixed_fingers, no_straightening, recipes) if variant else TWIN_CONFIG
        )
        cell_config = load_cell(cell_yaml)
        pitch_axis = cell_config.file.devices.pitch_axis is not None
        for seed in seed_list:
            progress.doing(f"seed {seed}")
            run = run_pallet(seed, pallet, speedup, timeout_s, cell_yaml, ideal=ideal, types=types)
            rows.append(_row(seed, run, each_seed))
            progress.advance()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return {
        "pallet": pallet,
        "types": str(types),
        "cell_recipes": str(cell_config.recipes_folder),
        "speedup": speedup,
        "ideal": ideal,
        "pitch_axis": pitch_axis,
        "pallets": rows,
        "totals": _totals(rows),
    }


def _row(seed: int, run: PalletRun, printed: bool) -> dict:
    """What the twin judged on one pallet (`printed`: and a line of it on stdout)."""
    if printed:
        print(
            f"seed {seed}: {run.end_state}, {run.delivered} of {run.takeable} takeable delivered, "
            f"{len(run.at_start['wickets'])} wickets, {run.wall_s:.0f} s",
            flush=True,
        )
    return {
        "seed": seed,
        "end_state": run.end_state,
        "wickets": len(run.at_start["wickets"]),
        "recipes": sorted({w["recipe"] for w in run.at_start["wickets"]}),
        "takeable": run.takeable,
        "delivered": run.delivered,
        "missed": len(run.missed),
        "missed_within_margin": run.missed_within_margin,
        "dropped": len(run.at_end["drops"]),
        "drops": [d.get("why", "") for d in run.at_end["drops"]],
        "touches": run.at_end["collisions"],
        "zone_violations": run.at_end["zone_violations"],
        "single_pin_grips": run.single_pin_grips,
        "wrong_wicket_grips": len(run.wrong_wicket_grips()),
        "empty_grips": run.empty_grips,
        "dealt_with": len(run.results),
        "straightened": sum(1 for r in run.results if r.outcome == DELIVERED and r.pushes),
        "pushes": len(run.at_end["pushes"]),
        "captures": run.captures,
        "release_cycles_s": run.release_cycles_s(),
        "grip_error_max_mm": np.max(np.abs(run.grip_errors_mm()), axis=0).tolist() if run.delivered else None,
        "grip_deviations_mm": run.grip_deviations_mm().tolist(),
        "left_reported": run.plc_cell.get("wickets_left"),
        "left_on_pallet": len(run.at_end["wickets"]),
        "left": [
            {"recipe": r.recipe, "marker_mm": r.marker_mm, "why": r.outcome.reason}
            for r in run.results
            if r.outcome is not None and r.outcome.kind == OutcomeKind.SKIPPED
        ],
        "commissioning": run.at_end["commissioning"],
        "wall_s": run.wall_s,
    }


def tables(report: dict) -> str:
    """The per-pallet table and the targets' verdicts, in Markdown."""
    rows, t = report["pallets"], report["totals"]
    per_pallet = markdown(
        [
            "seed",
            "recipe",
            "end",
            "wickets",
            "takeable",
            "delivered",
            "of them straightened / pushes",
            "missed (within the margin)",
            "dropped",
            "one-pin / wrong-wicket grips",
            "touches / zone lies",
            "left: reported / on it",
            "captures / delivered",
            "cycle median s",
        ],
        [
            [
                str(r["seed"]),
                ",".join(r["recipes"]),
                r["end_state"],
                str(r["wickets"]),
                str(r["takeable"]),
                str(r["delivered"]),
                f"{r['straightened']} / {r['pushes']}",
                f"{r['missed']} ({r['missed_within_margin']})",
                str(r["dropped"]),
                f"{r['single_pin_grips']} / {r['wrong_wicket_grips']}",
                f"{len(r['touches'])} / {len(r['zone_violations'])}",
                f"{r['left_reported']} / {r['left_on_pallet']}",
                f"{r['captures'] / r['delivered']:.2f}" if r["delivered"] else "-",
                f"{np.median(r['release_cycles_s']):.1f}" if r["release_cycles_s"] else "-",
            ]
            for r in rows
        ],
    )
    verdicts = markdown(
        ["target", "measured", ""],
        [
            [
                ">= 95 % of all the wickets on the pallets delivered",
                f"{t['delivered']} of {t['wickets']} ({t['delivered'] / max(t['wickets'], 1) * 100:.1f} %)",
                _met(t["delivered"] >= 0.95 * t["wickets"]),
            ],
            [
                "each remedy's share: delivered after a leaning pin was pushed upright",
                f"{t['straightened']} of {t['delivered']} delivered "
                f"({t['straightened'] / max(t['wickets'], 1) * 100:.1f} % of all), {t['pushes']} pushes",
                "",
            ],
            [
                "every wicket left on an ended pallet reported to the PLC",
                f"{t['left_reported']} reported, {t['left_on_pallet']} on the {t['ended']} pallets that ended Complete",
                _met(t["left_reported"] == t["left_on_pallet"]),
            ],
            [
                "100 % of the takeable wickets delivered",
                f"{t['delivered']} of {t['takeable']} ({t['delivered_share'] * 100:.1f} %)",
                _met(t["delivered"] == t["takeable"]),
            ],
            [
                "100 % of those takeable beyond the cell's grip margin delivered",
                f"{t['delivered']} of {t['takeable'] - t['missed_within_margin']} ({t['missed_within_margin']} "
                "missed within the margin)",
                _met(t["delivered"] == t["takeable"] - t["missed_within_margin"]),
            ],
            [
                "0 wrong-pin grips (one pin, or a wicket other than the one measured)",
                f"{t['single_pin_grips']} one-pin, {t['wrong_wicket_grips']} wrong-wicket "
                f"({t['empty_grips']} closings on no pin)",
                _met(t["single_pin_grips"] == 0 and t["wrong_wicket_grips"] == 0),
            ],
            [
                "0 touches and 0 zone bits that lied",
                f"{t['touches']} touches, {t['zone_violations']} zone violations",
                _met(t["sound"]),
            ],
            [
                "<= 4 captures per wicket",
                f"{t['captures_per_delivered']:.2f} per delivered wicket ({t['captures_per_wicket']:.2f} per wicket "
                "dealt with, skipped ones included)",
                _met(t["captures_per_delivered"] <= 4),
            ],
            [
                "<= 12 s per delivered wicket (UR10e), all in: the mean from release to release, every wait, "
                "push and skipped wicket between included (a pallet's overview before its first release not)",
                f"mean {t['cycle_mean_s']:.1f} s (median {t['cycle_median_s']:.1f} s, p95 {t['cycle_p95_s']:.1f} s)",
                _met(t["cycle_mean_s"] <= 12),
            ],
        ],
    )
    deviations = np.asarray(t["grip_deviations_mm"]).reshape(-1, 3)
    margin = (
        "the fingers' true offset to the pins less the cell's plan, per finger, tool frame, over "
        f"{len(deviations)} fingers closed: "
        + ", ".join(
            f"{axis} 4.5 sd {4.5 * np.std(deviations[:, k]):.2f} mm, max {np.max(np.abs(deviations[:, k])):.2f} mm"
            for k, axis in enumerate("xyz")
        )
        + " (what the grip margin, gripper.capture_margin_mm, must cover)"
        if len(deviations)
        else "no closing to judge the grip against its plan"
    )
    causes = markdown(
        ["what the reasons of the wickets left name", "wickets"],
        [[cause, str(count)] for cause, count in t["left_causes"].items()],
    )
    recipes = (  # the folders by name: the report's paths are this machine's
        f"the twin's wicket types from {Path(report['types']).name}/, "
        f"the cell's recipes from {Path(report['cell_recipes']).name}/"
    )
    return recipes + "\n\n" + per_pallet + "\n\n" + verdicts + "\n\n" + margin + "\n\n" + causes


def left_causes(reasons: list[str]) -> dict[str, int]:
    """How many of these reasons name each of LEFT_CAUSES, and how many none of them."""
    counts = {cause: sum(1 for why in reasons if words in why) for cause, words in LEFT_CAUSES.items()}
    counts["none of these"] = sum(1 for why in reasons if not any(words in why for words in LEFT_CAUSES.values()))
    return counts


def _totals(rows: list[dict]) -> dict:
    cycles = [c for r in rows for c in r["release_cycles_s"]]
    delivered, takeable = sum(r["delivered"] for r in rows), sum(r["takeable"] for r in rows)
    touches, zone_violations = sum(len(r["touches"]) for r in rows), sum(len(r["zone_violations"]) for r in rows)
    captures = sum(r["captures"] for r in rows)
    return {
        "pallets": len(rows),
        "wickets": sum(r["wickets"] for r in rows),
        "ended": sum(1 for r in rows if r["end_state"] == "COMPLETE"),  # a held pallet has left nothing yet
        "left_reported": sum(r["left_reported"] or 0 for r in rows if r["end_state"] == "COMPLETE"),
        "left_on_pallet": sum(r["left_on_pallet"] for r in rows if r["end_state"] == "COMPLETE"),
        "grip_deviations_mm": [d for r in rows for d in r["grip_deviations_mm"]],
        "delivered": delivered,
        "takeable": takeable,
        "missed_within_margin": sum(r["missed_within_margin"] for r in rows),
        "straightened": sum(r["straightened"] for r in rows),
        "pushes": sum(r["pushes"] for r in rows),
        "delivered_share": delivered / takeable if takeable else 1.0,
        "single_pin_grips": sum(r["single_pin_grips"] for r in rows),
        "wrong_wicket_grips": sum(r["wrong_wicket_grips"] for r in rows),
        "empty_grips": sum(r["empty_grips"] for r in rows),
        "dropped": sum(r["dropped"] for r in rows),
        "touches": touches,
        "zone_violations": zone_violations,
        "sound": touches == 0 and zone_violations == 0,
        "captures_per_wicket": captures / max(sum(r["dealt_with"] for r in rows), 1),
        "captures_per_delivered": captures / delivered if delivered else float("inf"),
        "cycle_median_s": float(np.median(cycles)) if cycles else float("nan"),
        "cycle_p95_s": float(np.percentile(cycles, 95)) if cycles else float("nan"),
        "cycle_mean_s": float(np.mean(cycles)) if cycles else float("nan"),
        "end_states": sorted({r["end_state"] for r in rows}),
        "left_causes": left_causes([left["why"] for r in rows for left in r["left"]]),
    }


def _met(ok: bool) -> str:
    return "**met**" if ok else "**not met**"
