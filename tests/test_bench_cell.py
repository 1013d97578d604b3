"""`wicket-cell bench cell` on one small pallet: it runs the twin and prints the figures it measured."""

from __future__ import annotations

import json
import math
import subprocess
import sys

from simulators.harness.run import PalletRun
from tests.sims import ON_THE_TWIN, ROOT, require_private_namespace

pytestmark = ON_THE_TWIN


def left_wicket(lean_deg: float) -> dict:
    """A wicket left on the pallet whose pins, 120 mm apart as the fingers, lean apart across AB by 2 x `lean_deg`."""
    s, c = math.sin(math.radians(lean_deg)), math.cos(math.radians(lean_deg))
    return {
        "not_takeable": "",
        "finger_spacing_mm": 120.0,
        "pins": [
            {"grip_point_mm": [60.0, 0.0, 100.0], "axis": [0.0, s, c]},
            {"grip_point_mm": [-60.0, 0.0, 100.0], "axis": [0.0, -s, c]},
        ],
    }


def test_a_missed_wicket_is_within_the_margin_when_only_the_full_tolerances_take_it() -> None:
    at_end = {"wickets": [left_wicket(9.8), left_wicket(5.0)], "drops": [], "deliveries": []}
    run = PalletRun(1, "1", "COMPLETE", at_end, at_end, [], [], 0.0, 0, 0.0, planned_tolerances=(4.5, 9.5), realtime={})
    assert len(run.missed) == 2 and run.missed_within_margin == 1


def test_bench_cell_prints_what_the_twin_judged_per_pallet_and_in_total() -> None:
    require_private_namespace()
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "cell.cli",
            "bench",
            "cell",
            "--seeds",
            "24",
            "--pallet",
            "1:s6-xlarge",
            "--speedup",
            "20",
            "--json",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    report = json.loads(result.stdout)
    (pallet,) = report["pallets"]
    assert pallet["seed"] == 24 and pallet["recipes"] == ["s6-xlarge"] and pallet["end_state"] == "COMPLETE"
    assert (
        pallet["wickets"] == 3
        and pallet["takeable"] == 2 == pallet["delivered"]
        and pallet["missed_within_margin"] == 0
    )
    assert len(pallet["pick_cycles_s"]) == 2 and all(2.0 < c < 30.0 for c in pallet["pick_cycles_s"])
    totals = report["totals"]
    assert totals["delivered_share"] == 1.0 and totals["single_pin_grips"] == 0
    assert totals["captures_per_wicket"] == pallet["captures"] / pallet["dealt_with"]


def test_bench_cell_refuses_a_bad_seed_range() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "cell.cli", "bench", "cell", "--seeds", "ten"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and "'ten': expected N or N-M" in result.stderr
