"""The cell controller end to end on the digital twin: Reset and Start from the PLC, a pallet to Complete."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from cell.config import load_cell
from drivers.plc_interface import ZONE_CONVEYOR_CLEAR, ZONE_PALLET_CLEAR, PalletStatus, State
from tests.sims import ON_THE_TWIN, ROOT, require_private_namespace, run_privately

pytestmark = ON_THE_TWIN


@pytest.fixture(scope="module")
def run() -> dict:
    return run_privately("tests.controller_checks", "states", timeout_s=900)


def test_reset_and_start_from_the_plc_run_the_pallet_to_complete(run) -> None:
    assert run["history"] == ["RESETTING", "IDLE", "STARTING", "EXECUTE", "COMPLETING", "COMPLETE"]
    cell = run["plc"]["cell"]
    assert cell["state"] == State.COMPLETE


def test_a_pallet_ended_with_wickets_on_it_says_how_many_to_the_plc_and_the_operator(run) -> None:
    """The pallet of seed 25 (three wickets) keeps one no gripper pose takes: the cell ends it, and every one the twin
    still has on it is one the cell reports, with its reason, in the journal and with its last capture."""
    on_pallet = run["truth"]["wickets"]
    skipped = [r for r in run["results"] if r["outcome"].startswith("skipped")]
    assert on_pallet and len(skipped) == len(on_pallet)
    cell = run["plc"]["cell"]
    assert cell["pallet_status"] == PalletStatus.COMPLETE_WICKETS_LEFT
    assert cell["wickets_left"] == len(on_pallet)
    assert cell["alarm"] == 80  # WicketsLeft: shown in Complete until the next Reset
    (pallet,) = run["journal"]["pallets"]
    assert pallet["wickets_left"] == len(on_pallet)
    listed = run["journal_left"].splitlines()
    assert listed[0].split() == ["pallet_id", "wicket_id", "recipe", "marker_mm", "reason", "image"]
    assert len(listed) == 1 + len(on_pallet)
    for result in skipped:
        assert any(result["outcome"].removeprefix("skipped: ") in line for line in listed[1:]), result["outcome"]
    images = [p["image"] for p in run["journal"]["picks"] if p["outcome"].startswith("skipped")]
    assert all(images) and set(images) <= set(run["images"])  # each one's last capture, saved
    for truth in on_pallet:  # each left wicket is the one the twin has there
        x, y = (row[3] for row in truth["T_pallet_marker"][:2])
        assert any((r["marker_mm"][0] - x) ** 2 + (r["marker_mm"][1] - y) ** 2 < 40.0**2 for r in skipped), truth


def test_the_plc_counts_each_wicket_the_twin_saw_delivered(run) -> None:
    delivered = [r for r in run["results"] if r["outcome"] == "delivered"]
    assert delivered and len(run["truth"]["deliveries"]) == len(delivered)
    cell = run["plc"]["cell"]
    assert cell["placed_seq"] == cell["wickets_placed"] == len(delivered)
    assert run["plc"]["delivered"] == len(delivered)  # the PLC's conveyor indexed once per wicket
    assert run["truth"]["drops"] == [] and run["truth"]["collisions"] == []


def test_the_journal_holds_every_state_entered_every_pick_and_the_pallet(run) -> None:
    journal = run["journal"]
    assert [e["state"] for e in journal["events"] if e["kind"] == "state"] == run["history"]
    picks = journal["picks"]
    assert [p["outcome"] for p in picks] == [r["outcome"] for r in run["results"]]
    assert all(p["ended_s"] >= p["started_s"] for p in picks)
    assert all(p["cycle_s"] > 0 for p in picks if p["outcome"] == "delivered")
    (pallet,) = journal["pallets"]
    assert pallet["status"] == "complete" and pallet["ended_s"] is not None


def test_the_robot_is_out_of_both_zones_at_the_end(run) -> None:
    assert run["plc"]["cell"]["zones"] == ZONE_PALLET_CLEAR | ZONE_CONVEYOR_CLEAR
    assert not [a for a in run["plc"]["alarms"] if a.startswith("interlock")]


def test_make_demo_runs_the_twin_and_reports_what_it_judged(tmp_path) -> None:
    require_private_namespace()
    report = tmp_path / "report"
    result = subprocess.run(
        [sys.executable, "-m", "cell.cli", "demo", "--report", str(report)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    out = result.stdout
    assert "end state COMPLETE; 12 wickets on the pallet" in out
    delivered = int(out.split("delivered (as the twin judged): ")[1].split(";")[0])
    assert delivered >= 1 and "dropped: 0; touches: 0; takeable left on the pallet: " in out
    left, within = (
        int(n) for n in re.search(r"left on the pallet: (\d+) \((\d+) within the cell's grip margin", out).groups()
    )
    assert left == within  # every takeable wicket left was one the cell would not risk a one-pin grip on
    assert (
        "cycle time, release to release, every wait included: median " in out and "grip error against the truth" in out
    )
    assert "zone bits that lied: 0" in out and "grips of a wicket other than the one measured: 0" in out
    reported, words, on_pallet = re.search(
        r"left on the pallet, as the cell reported: (\d+) \(to the PLC: wickets_left (\d+), pallet_status 4, "
        r"alarm 80\); the twin has (\d+) on it",
        out,
    ).groups()
    assert reported == words == on_pallet and int(on_pallet) > 0  # every wicket left is reported
    images = re.findall(r"  left: .+ at \(-?\d+, -?\d+\) mm: .+; left/(\S+\.png)", out)
    assert len(set(images)) == len(images) == int(on_pallet)  # each its own wicket's
    assert all((report / "left" / name).is_file() for name in images)
    assert (report / "summary.txt").read_text().strip() in out
    logged = [json.loads(line) for line in (report / "demo.log").read_text().splitlines()]  # the log, as on stderr
    assert logged[0]["event"] == "work_started" and {"cell.controller", "cell.packml"} <= {e["logger"] for e in logged}
    # the next pallet, of the same type, is one the line asks another type of: rejected, none of it fed
    asked, alarm_text = re.search(
        r"next pallet, the line asking for recipe (\d+): end state COMPLETE; pallet_status 3 \(rejected\), alarm 81: "
        r"(.+)",
        out,
    ).groups()
    assert "rejected: the line asks for " in alarm_text and f"(recipe {asked}), the cell found " in alarm_text
    assert "s2-small" in alarm_text.split("the cell found ")[1]  # what it found, by name
    assert "delivered from it (as the twin judged): 0;" in out
    for plot in ("grip-errors.png", "cycle-times.png", "pallet-map.png"):
        assert (report / plot).stat().st_size > 10_000
    captures = sorted(p.name for p in (report / "captures").glob("*.png"))
    shots = len(load_cell(ROOT / "config" / "cell-twin.yaml").overview_plan.centres_mm)  # the twin's 6
    assert captures[: shots + 1] == ["001-reference.png"] + [
        f"{i + 1:03d}-overview-{i}.png" for i in range(1, shots + 1)
    ]  # in the order taken
    assert any("-pinA-" in c for c in captures)
    results = json.loads((report / "results.json").read_text())
    assert (
        sum(r["outcome"] == "delivered" for r in results["results"])
        == delivered
        == len(results["twin_at_end"]["deliveries"])
    )
