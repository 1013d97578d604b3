"""`wicket-cell bench vision`: time per overview frame (find-wickets) and per close-up (measure-pin).

Frames are rendered first, then the vision alone is timed on one thread, frame by frame.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import cv2
import numpy as np

from simulators.bench.scenes import top_layer_wickets
from simulators.bench.tables import markdown
from simulators.scene.lenses import CLOSE_OPTICS, FIRST_DISTANCE_MM, WIDE_OPTICS
from simulators.scene.render import Renderer
from simulators.scene.views import view_over
from simulators.scene.world import generate_pallet
from vision.config import CLOSE_CAMERA, SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.pins import measure_pins
from vision.wickets import find_wickets

SEED_BASE = 800_000  # kept out of the tests' seeds (tests/test_bench_seeds.py)


def _timings(function, frames: list[np.ndarray], repeats: int) -> dict:
    times = []
    for _ in range(repeats):
        for frame in frames:
            start = time.perf_counter()
            function(frame)
            times.append(time.perf_counter() - start)
    ms = np.array(times) * 1000
    return {
        "frames": len(times),
        "median_ms": round(float(np.median(ms)), 2),
        "p95_ms": round(float(np.percentile(ms, 95)), 2),
    }


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10, help="distinct frames of each kind (default 10)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=SEED_BASE)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    book = load_recipes(SHIPPED_RECIPES)
    wide = load_camera(WIDE_CAMERA)
    close = load_camera(CLOSE_CAMERA)
    overview_renderer = Renderer(wide, WIDE_OPTICS)
    closeup_renderer = Renderer(close, CLOSE_OPTICS)
    overviews, closeups = [], []
    for k in range(args.frames):
        pallet = generate_pallet(list(book.recipes), seed=args.seed + k, layers=2)
        wicket = top_layer_wickets(pallet)[0]
        overviews.append(
            overview_renderer.render(pallet, view_over(wicket.marker_center, FIRST_DISTANCE_MM), seed=k).image
        )
        closeups.append(closeup_renderer.render(pallet, view_over(wicket.pins[0].top_center, 300.0), seed=k).image)
    # The first call loads the compiled outline fit (or compiles it once after an install): not per frame.
    start = time.perf_counter()
    measure_pins(closeups[0], close)
    warm_up_s = time.perf_counter() - start
    report: dict[str, Any] = {
        "image_px": list(wide.image_size),
        "warm_up_s": round(warm_up_s, 2),
        "threads": 1,
        "overview_find_wickets": _timings(lambda f: find_wickets(f, wide, book), overviews, args.repeats),
        "closeup_measure_pin": _timings(lambda f: measure_pins(f, close), closeups, args.repeats),
        "targets_ms": {"overview_median": 50.0, "closeup_median": 10.0},
    }
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(
            f"Vision time per 1600 x 1200 Mono8 frame, one thread ({args.frames} frames x {args.repeats}; first call "
            f"{warm_up_s:.2f} s, not counted):\n"
        )
        rows = []
        for key, label, target in (
            ("overview_find_wickets", "overview (find-wickets)", 50.0),
            ("closeup_measure_pin", "close-up (measure-pin)", 10.0),
        ):
            row = report[key]
            verdict = "met" if row["median_ms"] <= target else "not met"
            rows.append(
                [label, f"{row['median_ms']:.2f} ms", f"{row['p95_ms']:.2f} ms", f"{target:g} ms, **{verdict}**"]
            )
        print(markdown(["frame", "median", "p95", "target (median)"], rows))
    return 0
