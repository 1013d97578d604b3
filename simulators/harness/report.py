"""The demo's report folder: the summary, every result as JSON, the annotated captures and the plots
(grip errors against the truth, cycle-time histogram, the pallet map with each wicket's outcome)."""

from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from cell.captures import Shot
from cell.results import OutcomeKind, left_behind
from drivers.plc_interface import PalletStatus
from simulators.harness.run import PalletRun

IMAGE_SCALE = 0.5  # annotated captures are kept at half size
MAX_IMAGES = 60


class CaptureFolder:
    """Keeps the cell's annotated captures as PNG files, numbered in the order they were taken."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.count = 0
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob("*.png"):  # an earlier run's
            old.unlink()

    def __call__(self, shot: Shot) -> None:
        self.count += 1
        if self.count <= MAX_IMAGES:
            small = cv2.resize(shot.annotate(), None, fx=IMAGE_SCALE, fy=IMAGE_SCALE, interpolation=cv2.INTER_AREA)
            cv2.imwrite(str(self.folder / f"{self.count:03d}-{shot.name}.png"), small)


def summary(run: PalletRun) -> str:
    """What the twin judged, the skip reasons, the wickets the cell said it left (each with its last capture,
    as the cell saved it in the report's left/), the captures, the true grip error and the cycle time."""
    lines = [
        f"end state {run.end_state}; {len(run.at_start['wickets'])} wickets on the pallet, "
        f"{sum(1 for w in run.at_start['wickets'] if not w['not_takeable'])} of them takeable at the start (as the "
        "twin judged)",
        f"delivered (as the twin judged): {run.delivered}; dropped: {len(run.at_end['drops'])}; "
        f"touches: {len(run.at_end['collisions'])}; takeable left on the pallet: {len(run.missed)} "
        f"({run.missed_within_margin} within the cell's grip margin: skipped on purpose)",
        f"grips on one pin only: {run.single_pin_grips}; closings on no pin: {run.empty_grips}; "
        f"grips of a wicket other than the one measured: {len(run.wrong_wicket_grips())}; "
        f"zone bits that lied: {len(run.at_end['zone_violations'])}",
        f"the twin's commissioning errors: {run.at_end['commissioning']}",
    ]
    reasons = [r.outcome.reason for r in run.results if r.outcome is not None and r.outcome.kind == OutcomeKind.SKIPPED]
    kinds = Counter(_kind(reason) for reason in reasons)  # one line per kind of reason
    for kind, count in kinds.most_common():
        example = next(r for r in reasons if _kind(r) == kind)
        lines.append(f"skipped {count}: {kind} (e.g. {example})")
    left = left_behind(run.results)
    lines.append(
        f"left on the pallet, as the cell reported: {len(left)} (to the PLC: wickets_left "
        f"{run.plc_cell.get('wickets_left')}, pallet_status {run.plc_cell.get('pallet_status')}, alarm "
        f"{run.plc_cell.get('alarm')}); the twin has {len(run.at_end['wickets'])} on it"
    )
    for result in left:
        assert result.outcome is not None and result.marker_mm is not None
        image = f"left/{result.image}" if result.image else "its capture not saved"
        x, y = (round(v) for v in result.marker_mm[:2])
        lines.append(f"  left: {result.recipe or 'unknown type'} at ({x}, {y}) mm: {result.outcome.reason}; {image}")
    per_delivered = run.captures_per_delivered()
    lines.append(
        f"captures: {run.captures} for {len(run.results)} wickets dealt with ({run.captures_per_wicket():.1f} each, "
        f"overview shots and the calibration check included); "
        + (f"{per_delivered:.1f} per delivered wicket" if per_delivered is not None else "none delivered")
    )
    errors = run.grip_errors_mm()
    if len(errors):
        lines.append(
            "grip error against the truth, per finger, tool frame (mm): "
            + ", ".join(f"{axis} max {np.max(np.abs(errors[:, k])):.2f}" for k, axis in enumerate("xyz"))
        )
    cycles = run.release_cycles_s()
    if cycles:
        lines.append(
            f"cycle time, release to release, every wait included: median {np.median(cycles):.1f} s, "
            f"mean {np.mean(cycles):.1f} s, max {max(cycles):.1f} s over {len(cycles)} intervals"
        )
    lines.append(f"wall time: {run.wall_s:.0f} s")
    if run.next_pallet is not None:
        lines += _next_pallet(run.next_pallet)
    return "\n".join(lines)


def _next_pallet(next_pallet: dict) -> list[str]:
    """The pallet the line brought next, asking for a recipe by number: what the cell did with it."""
    cell = next_pallet["plc_cell"]
    status = PalletStatus(cell["pallet_status"])
    return [
        f"next pallet, the line asking for recipe {next_pallet['asked_for']}: end state {next_pallet['end_state']}; "
        f"pallet_status {int(status)} ({status.name.lower().replace('_', ' ')}), alarm {cell['alarm']}: "
        f"{next_pallet['alarm_text'] or 'none'}",
        f"  delivered from it (as the twin judged): {next_pallet['delivered']}; the twin has "
        f"{next_pallet['wickets']} on it",
    ]


def _kind(reason: str) -> str:
    """A skip reason with its numbers taken out: the reasons of one kind read alike."""
    return re.sub(r"-?\d+(\.\d+)?", "N", reason)


def write_report(run: PalletRun, folder: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.txt").write_text(summary(run) + "\n")
    (folder / "results.json").write_text(
        json.dumps(
            {
                "seed": run.seed,
                "pallet": run.pallet,
                "end_state": run.end_state,
                "results": [r.as_record() for r in run.results],
                "twin_at_end": run.at_end,
                "moves": run.moves,
                "next_pallet": run.next_pallet,
            },
            indent=1,
        )
    )
    errors = run.grip_errors_mm()
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    for k, (axis, name) in enumerate(zip(axes, "xyz", strict=True)):
        axis.hist(errors[:, k] if len(errors) else [], bins=20, color="tab:blue")
        axis.set(title=f"grip error along tool {name}", xlabel="mm (truth - finger)", ylabel="fingers")
    figure.tight_layout()
    figure.savefig(folder / "grip-errors.png", dpi=100)
    plt.close(figure)

    figure, axis = plt.subplots(figsize=(6, 3.5))
    axis.hist(run.release_cycles_s(), bins=15, color="tab:green")
    axis.set(title="cycle time, one release to the next", xlabel="s", ylabel="intervals")
    figure.tight_layout()
    figure.savefig(folder / "cycle-times.png", dpi=100)
    plt.close(figure)

    delivered = {d["wicket"] for d in run.at_end["deliveries"]}
    dropped = {d["wicket"] for d in run.at_end["drops"]}
    left = {w["index"]: w for w in run.at_end["wickets"]}
    figure, axis = plt.subplots(figsize=(9, 6))
    x, y = 1130.0, 730.0
    axis.plot([0, x, x, 0, 0], [0, 0, y, y, 0], color="black")
    styles = {
        "delivered": "tab:green",
        "dropped": "tab:orange",
        "not takeable, left": "tab:gray",
        "takeable, missed": "tab:red",
    }
    for wicket in run.at_start["wickets"]:
        index = wicket["index"]
        outcome = (
            "delivered"
            if index in delivered
            else "dropped"
            if index in dropped
            else "takeable, missed"
            if index in left and not left[index]["not_takeable"]
            else "not takeable, left"
        )
        marker = np.array(wicket["T_pallet_marker"])
        pins = np.array([p["top_center_mm"] for p in wicket["pins"]])
        axis.plot(pins[:, 0], pins[:, 1], "o-", color=styles[outcome], label=outcome)
        axis.annotate(str(index), (marker[0, 3], marker[1, 3]), ha="center", fontsize=8)
    handles, labels = axis.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    axis.legend(unique.values(), unique.keys(), loc="upper right", fontsize=8)
    axis.set(
        title=f"pallet map, seed {run.seed}: each wicket's pins and outcome",
        xlabel="x mm",
        ylabel="y mm",
        aspect="equal",
    )
    figure.tight_layout()
    figure.savefig(folder / "pallet-map.png", dpi=100)
    plt.close(figure)
