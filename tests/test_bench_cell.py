"""`wicket-cell bench cell` on one small pallet: it runs the twin and prints the figures it measured."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cell.config import load_cell
from cell.overview import PIN_NOT_FOUND
from cell.pick import PUSH_OUT_OF_REACH, TOUCHES_WALL, UNTAKEABLE
from cell.results import DELIVERED, PickResult
from cell.straighten import LeaningPin, plan_push
from simulators.bench.cell import left_causes
from simulators.harness.run import EXPOSURE_S, TRANSFER_S, TWIN_CONFIG, PalletRun
from tests.sims import ON_THE_TWIN, ROOT, require_private_namespace
from vision.config import NEW_TYPES, SHIPPED_RECIPES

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
    run = PalletRun(
        1, "1", "COMPLETE", at_end, at_end, [], [], 0.0, 0, 0.0, planned_tolerances=(4.5, 9.5), realtime={}, plc_cell={}
    )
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
    assert pallet["seed"] == 24 and pallet["recipes"] == ["s6-xlarge"]
    assert pallet["end_state"] == "COMPLETE", result.stderr[-3000:]  # the cell's log says why it held
    # with the pitch axis all three are takeable; the third stands so near a wall that the tool's body, kept
    # 10 mm off it, fits only with the grip leaned away from it
    assert pallet["wickets"] == 3 and pallet["takeable"] == 3 and pallet["delivered"] == 3
    assert pallet["left_reported"] == pallet["left_on_pallet"] == 0
    assert len(pallet["release_cycles_s"]) == 2 and all(2.0 < s < 60.0 for s in pallet["release_cycles_s"])
    assert pallet["touches"] == [] and pallet["zone_violations"] == [] and pallet["commissioning"]["pallet_placement"]
    totals = report["totals"]
    assert totals["delivered_share"] == 1.0 and totals["single_pin_grips"] == 0 == totals["wrong_wicket_grips"]
    assert totals["captures_per_wicket"] == pallet["captures"] / pallet["dealt_with"]
    assert totals["captures_per_delivered"] == pallet["captures"] / 3 and totals["sound"]
    assert Path(report["types"]) == Path(report["cell_recipes"]) == SHIPPED_RECIPES.resolve()  # the twin's own


def pallet_run(at_end: dict, results: list | None = None, moves: list | None = None) -> PalletRun:
    return PalletRun(1, "1", "COMPLETE", at_end, at_end, results or [], moves or [], 0.0, 6, 0.0, (4.5, 9.5), {}, {})


def grip_at(tcp_mm: list[float], marker_mm: list[float] | None) -> dict:
    return {"wicket": 3 if marker_mm else None, "held": (True, True), "tcp_mm": tcp_mm, "marker_mm": marker_mm}


def test_a_neighbour_gripped_on_both_pins_is_a_wrong_wicket_grip() -> None:
    measured = PickResult("s1-mini", DELIVERED, 2, grip_mm=[500.0, 300.0, 100.0], marker_mm=[500.0, 240.0, 80.0])
    right = grip_at([501.0, 300.5, 100.0], [502.0, 241.0, 80.0])  # the wicket the cell measured, within mm
    neighbour = grip_at([500.5, 300.0, 100.0], [500.0, 420.0, 80.0])  # both pins of the next wicket along y
    unplanned = grip_at([900.0, 100.0, 100.0], [900.0, 40.0, 80.0])  # a grip no result of the cell planned
    at_end = {"grips": [right, neighbour, unplanned], "deliveries": [], "drops": [], "wickets": []}
    wrong = pallet_run(at_end, [measured]).wrong_wicket_grips()
    assert [w["grip"] for w in wrong] == [neighbour, unplanned]
    assert wrong[1]["why"] == "no result of the cell planned this grip"


def test_the_cycle_runs_release_to_release_with_moves_at_their_simulated_time_and_renders_as_a_camera() -> None:
    at_end = {
        "deliveries": [{"wall_s": 100.0}, {"wall_s": 112.0}, {"wall_s": 120.0}],
        "renders": [(103.0, 104.0), (110.0, 110.5)],  # 1.5 s of the twin's rendering in the first interval
        "drops": [],
        "grips": [],
        "wickets": [],
    }
    moves = [{"started_wall": 105.0, "wall_s": 0.5, "sim_s": 5.0}]  # a 5 s move the speed-up made 0.5 s
    cycles = pallet_run(at_end, moves=moves).release_cycles_s()
    camera = EXPOSURE_S + TRANSFER_S
    assert cycles == pytest.approx([12.0 - 1.5 + 2 * camera + 4.5, 8.0])
    assert pallet_run(at_end).captures_per_delivered() == 2.0  # six captures, three delivered


def test_bench_cell_refuses_a_bad_seed_range() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "cell.cli", "bench", "cell", "--seeds", "ten"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and "'ten': expected N or N-M" in result.stderr


def test_a_close_up_far_off_the_truth_is_a_wrong_measurement_not_a_lost_one(monkeypatch) -> None:
    from types import SimpleNamespace

    import numpy as np

    from simulators.bench import accuracy
    from simulators.scene.lenses import CLOSE_OPTICS
    from simulators.scene.render import Nuisances, Renderer
    from vision.config import CLOSE_CAMERA, SHIPPED_RECIPES, load_camera, load_recipes

    camera = load_camera(CLOSE_CAMERA)
    recipe = load_recipes(SHIPPED_RECIPES).by_name("s4-medium")
    far_off = [SimpleNamespace(top_center_mm=np.array([0.0, 0.0, 5000.0]))]  # a pin measured metres from the truth
    monkeypatch.setattr(accuracy, "measure_pins", lambda image, camera, pin: far_off)
    row = accuracy._close_up_errors(
        camera, recipe, Renderer(camera, CLOSE_OPTICS), Nuisances(), 28.0, "xyz", 2, 400_000
    )
    assert (row["pins"], row["lost"], row["wrong"]) == (0, 0, 2)
    monkeypatch.setattr(accuracy, "measure_pins", lambda image, camera, pin: [])
    row = accuracy._close_up_errors(
        camera, recipe, Renderer(camera, CLOSE_OPTICS), Nuisances(), 28.0, "xyz", 2, 400_000
    )
    assert (row["lost"], row["wrong"]) == (2, 0)


def test_the_twins_variants_name_the_gripper_and_the_straightening_asked_for(tmp_path) -> None:
    """`bench cell --fixed-fingers` and `--no-straightening`: the twin's cell.yaml without them, and nothing else
    changed."""
    from cell.config import load_cell
    from simulators.harness.run import TWIN_CONFIG, twin_variant

    twin = load_cell(TWIN_CONFIG).file
    fixed = load_cell(twin_variant(tmp_path, fixed_fingers=True)).file
    both = load_cell(twin_variant(tmp_path, fixed_fingers=True, no_straightening=True)).file
    leaning = load_cell(twin_variant(tmp_path, no_straightening=True)).file
    assert twin.devices.pitch_axis is not None and twin.straightening.enabled
    assert fixed.devices.pitch_axis is None and fixed.straightening.enabled
    assert both.devices.pitch_axis is None and not both.straightening.enabled
    assert leaning.devices.pitch_axis == twin.devices.pitch_axis and not leaning.straightening.enabled
    assert leaning.gripper == twin.gripper and leaning.straightening.springback == twin.straightening.springback
    taught = load_cell(twin_variant(tmp_path, recipes=NEW_TYPES))
    assert {r.name for r in taught.recipes.recipes} == {"t-narrow", "t-wide"}
    files = ("recipes", "camera_file", "hand_eye_file")  # the variant's paths are absolute
    assert taught.file.model_copy(update={key: getattr(twin, key) for key in files}) == twin  # nothing else changed


def test_the_reasons_of_the_wickets_left_are_counted_by_what_they_name() -> None:
    config = load_cell(TWIN_CONFIG)
    steep = LeaningPin(np.array([500.0, 300.0, 150.0]), np.array([np.sin(1.1), 0.0, np.cos(1.1)]), 120.0)
    too_steep = plan_push(0, steep, config.recipes.by_name("s2-small").pin, 190.0, config)
    assert isinstance(too_steep, str)
    reasons = [
        f"{UNTAKEABLE}: the best needs 150 % of the axis tolerance less its margin; not pushed: "
        f"pin A: {PUSH_OUT_OF_REACH}; pin B: {too_steep}",
        TOUCHES_WALL,
        f"{PIN_NOT_FOUND} at the second distance",
        "the wicket was lost from the gripper",
    ]
    counts = left_causes(reasons)
    assert counts["a push out of the arm's reach"] == counts["a pin steeper than a push may take"] == 1
    assert counts["the tool would touch a wall"] == counts["a pin not found"] == 1
    assert counts["a push into a wall"] == 0 and counts["none of these"] == 1
