"""`wicket-cell bench cell`: the cell controller on the digital twin over many seeded pallets.

Each pallet is a fresh twin, worked from Reset and Start (sent through the PLC simulator) to its end
state. The twin judges: which wickets a gripper pose can take at all, which were delivered, which
grips held one pin only. Targets (issue 5): 100 % of the takeable wickets delivered, 0 wrong-pin
grips, <= 4 captures per wicket on average, <= 12 s per wicket with the UR10e. Runs in a private
network namespace (it re-runs itself in one).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from simulators import netns
from simulators.bench.tables import markdown

DEFAULT_SEEDS = "1000-1019"  # no test uses these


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
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if not netns.private():
        why = netns.available()
        if why:
            parser.error(f"the twin needs a private network namespace: {why}")
        return netns.rerun_privately(["bench", "cell", *argv])
    from simulators.harness.run import run_pallet

    rows = []
    for seed in args.seeds:
        run = run_pallet(seed, args.pallet, args.speedup, args.timeout_s)
        picks = run.pick_cycles_s()
        rows.append(
            {
                "seed": seed,
                "end_state": run.end_state,
                "wickets": len(run.at_start["wickets"]),
                "recipes": sorted({w["recipe"] for w in run.at_start["wickets"]}),
                "takeable": run.takeable,
                "delivered": run.delivered,
                "missed": len(run.missed),
                "missed_within_margin": run.missed_within_margin,
                "dropped": len(run.at_end["drops"]),
                "touches": len(run.at_end["collisions"]),
                "single_pin_grips": run.single_pin_grips,
                "empty_grips": run.empty_grips,
                "dealt_with": len(run.results),
                "captures": run.captures,
                "cycle_s_all_in": run.cycle_s,
                "pick_cycles_s": picks,
                "grip_error_max_mm": np.max(np.abs(run.grip_errors_mm()), axis=0).tolist() if run.delivered else None,
                "wall_s": run.wall_s,
            }
        )
        if not args.json:
            print(
                f"seed {seed}: {run.end_state}, {run.delivered} of {run.takeable} takeable delivered, "
                f"{len(run.at_start['wickets'])} wickets, {run.wall_s:.0f} s",
                flush=True,
            )
    totals = _totals(rows)
    if args.json:
        print(json.dumps({"pallet": args.pallet, "speedup": args.speedup, "pallets": rows, "totals": totals}, indent=1))
        return 0
    print()
    print(
        markdown(
            [
                "seed",
                "recipe",
                "end",
                "wickets",
                "takeable",
                "delivered",
                "missed (within the margin)",
                "dropped",
                "one-pin grips",
                "captures / wicket",
                "own cycle median s",
                "all-in s / delivered",
            ],
            [
                [
                    str(r["seed"]),
                    ",".join(r["recipes"]),
                    r["end_state"],
                    str(r["wickets"]),
                    str(r["takeable"]),
                    str(r["delivered"]),
                    f"{r['missed']} ({r['missed_within_margin']})",
                    str(r["dropped"]),
                    str(r["single_pin_grips"]),
                    f"{r['captures'] / max(r['dealt_with'], 1):.2f}",
                    f"{np.median(r['pick_cycles_s']):.1f}" if r["pick_cycles_s"] else "-",
                    f"{r['cycle_s_all_in']:.1f}" if r["cycle_s_all_in"] else "-",
                ]
                for r in rows
            ],
        )
    )
    print()
    t = totals
    print(
        markdown(
            ["target", "measured", ""],
            [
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
                    "0 wrong-pin grips",
                    f"{t['single_pin_grips']} one-pin grips ({t['empty_grips']} closings on no pin)",
                    _met(t["single_pin_grips"] == 0),
                ],
                [
                    "<= 4 captures per wicket",
                    f"{t['captures_per_wicket']:.2f} (every capture over every wicket dealt with)",
                    _met(t["captures_per_wicket"] <= 4),
                ],
                [
                    "<= 12 s per wicket (UR10e): a delivered wicket's own cycle",
                    f"median {t['own_cycle_median_s']:.1f} s, p95 {t['own_cycle_p95_s']:.1f} s",
                    _met(t["own_cycle_median_s"] <= 12),
                ],
                [
                    "<= 12 s per wicket (UR10e): all the pallets' time per delivered wicket",
                    f"{t['all_in_s']:.1f} s (overview shots and the skipped wickets' close-ups included)",
                    _met(t["all_in_s"] <= 12),
                ],
            ],
        )
    )
    return 0


def _totals(rows: list[dict]) -> dict:
    picks = [c for r in rows for c in r["pick_cycles_s"]]
    delivered, takeable = sum(r["delivered"] for r in rows), sum(r["takeable"] for r in rows)
    all_in = [r["cycle_s_all_in"] * r["delivered"] for r in rows if r["cycle_s_all_in"]]
    return {
        "pallets": len(rows),
        "delivered": delivered,
        "takeable": takeable,
        "missed_within_margin": sum(r["missed_within_margin"] for r in rows),
        "delivered_share": delivered / takeable if takeable else 1.0,
        "single_pin_grips": sum(r["single_pin_grips"] for r in rows),
        "empty_grips": sum(r["empty_grips"] for r in rows),
        "dropped": sum(r["dropped"] for r in rows),
        "touches": sum(r["touches"] for r in rows),
        "captures_per_wicket": sum(r["captures"] for r in rows) / max(sum(r["dealt_with"] for r in rows), 1),
        "own_cycle_median_s": float(np.median(picks)) if picks else float("nan"),
        "own_cycle_p95_s": float(np.percentile(picks, 95)) if picks else float("nan"),
        "all_in_s": sum(all_in) / delivered if delivered else float("nan"),
        "end_states": sorted({r["end_state"] for r in rows}),
    }


def _met(ok: bool) -> str:
    return "**met**" if ok else "**not met**"
