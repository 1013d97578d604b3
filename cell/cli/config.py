"""`wicket-cell config check CELL.yaml`: load and validate a cell configuration, and say what it holds."""

from __future__ import annotations

import argparse
import json

import numpy as np

from cell.config import load_cell


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("config", help="the cell.yaml to check (its camera, hand-eye and recipe files too)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    config = load_cell(args.config)  # a ConfigError reaches the dispatcher: one line naming file and key
    devices = config.file.devices
    plan = config.overview_plan  # one that leaves a gap was refused at load
    summary = {
        "file": str(config.path),
        "robot": f"{devices.robot.model} at {devices.robot.host}",
        "plc": f"{devices.plc.host}:{devices.plc.port} (base {devices.plc.base})",
        "camera": f"{devices.camera.kind} at {devices.camera.address}",
        "image_px": list(config.camera.image_size),
        "hand_eye_offset_mm": np.round(config.T_tool_camera[:3, 3], 2).tolist(),
        "recipes": [r.name for r in config.recipes.recipes],
        "policies": config.file.policies.model_dump(mode="json"),
        "overview": {
            "shots": len(plan.centres_mm),
            "grid": list(plan.grid),
            "footprint_mm": [round(side, 1) for side in plan.size_mm],
            "least_overlap_mm": None if plan.overlap_mm is None else round(plan.overlap_mm, 1),
            "needed_overlap_mm": round(plan.needed_mm, 1),
        },
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{summary['file']}: valid")
        for key, value in summary.items():
            if key != "file":
                print(f"  {key}: {value}")
    return 0
