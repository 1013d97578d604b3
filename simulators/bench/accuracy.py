"""`wicket-cell bench accuracy`: the thesis' tests 3-5 on the digital twin, against exact truth.

Test 3: pins from the first capture distance, camera translated in z, x, xy, xyz, and under shadow.
Tests 4-5: pin top, gripping point and theta from the second capture distance, for pins tilted 0 to
80 deg and lying anywhere within +-20 mm of the image centre (and +-20 mm in distance). Errors are
against the renderer's truth: 4.5 sigma is 4.5 x the sample SD of the error, max the largest |error|.
A close-up whose pin nearest the truth is more than 10 mm off it is a wrong measurement, counted as
such (and left out of the spreads); one with no pin found is lost. The renderer's camera is the
true one, off the camera file the vision measures with by the commissioning errors drawn from the
seed (simulators/cell/commissioning.py); `--ideal` renders with the file itself.
The thesis' own scaling model runs on the same images for comparison.
`--variants` runs the steep pins (50-80 deg) instead, once per renderer appearance
(simulators/scene/render.py: APPEARANCES): the same scenes in another look each time.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from simulators import progress
from simulators.bench.scenes import top_layer_wickets, with_pin_tilt
from simulators.bench.tables import markdown, mm
from simulators.cell.commissioning import drawn
from simulators.scene.lenses import CLOSE_OPTICS, FIRST_DISTANCE_MM, SECOND_DISTANCE_MM, WIDE_OPTICS
from simulators.scene.render import APPEARANCES, HARSH, Nuisances, Renderer
from simulators.scene.views import view_over
from simulators.scene.world import generate_pallet
from vision.camera import CameraModel
from vision.config import CLOSE_CAMERA, SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.pins import measure_pins
from vision.stats import error_summary
from vision.wickets import find_wickets

THETAS_DEG = (0.0, 10.0, 28.0, 45.0, 67.0, 80.0)
STEEP_THETAS_DEG = (50.0, 60.0, 70.0, 80.0)
MOTIONS = ("z", "x", "xy", "xyz", "shadow")
MOTION_TILT_DEG = 28.0
LOG_FILE = "bench-accuracy.log"  # on a terminal, where the log goes (a progress line stands for it)
SEED_BASE = 900_000  # kept out of the tests' seeds (tests/test_bench_seeds.py)
# Thesis Tables 5.8 (first distance, max 4.5 sigma), 5.10 (top centre, with error correction) and
# 5.13 (gripping point, with error correction), mm.
THESIS_FIRST = {"x": 18.524, "y": 18.752, "z": 40.650}
THESIS_TOP = {
    0: (1.086, 1.677, 1.707),
    28: (0.945, 1.661, 1.608),
    45: (1.162, 1.728, 1.160),
    67: (0.958, 1.7203, 0.933),
}
THESIS_GRIP = {
    0: (1.086, 1.677, 1.814),
    28: (1.285, 3.401, 3.438),
    45: (1.382, 1.485, 4.451),
    67: (2.065, 1.589, 5.949),
}
THESIS_THETA_MAX = {0: 4.222, 28: 4.450, 45: 4.609, 67: 5.010}


def _summary(errors: list[np.ndarray]) -> dict:
    data = np.array(errors)
    out = {}
    for i, axis in enumerate("xyz"[: data.shape[1]] if data.ndim == 2 else "v"):
        s = error_summary(data[:, i] if data.ndim == 2 else data)
        out[axis] = {
            "mean": round(s.mean, 4),
            "sd": round(s.sd, 4),
            "4.5sigma": round(s.four_five_sigma, 4),
            "max": round(s.max_abs, 4),
        }
    return out


WRONG_MM = 10.0  # a pin measured farther than this from the truth is a wrong measurement


def true_camera(camera: CameraModel, seed0: int, ideal: bool) -> CameraModel:
    """The camera the renderer exposes with: the file's own (`ideal`) or as a commissioned cell's truly is."""
    return camera if ideal else drawn(seed0).camera(camera)


def first_distance(samples: int, nuisances: Nuisances, seed0: int, ideal: bool = False) -> dict:
    camera = load_camera(WIDE_CAMERA)
    book = load_recipes(SHIPPED_RECIPES)
    renderer = Renderer(true_camera(camera, seed0, ideal), WIDE_OPTICS, nuisances)
    rng = np.random.default_rng(seed0)
    results: dict[str, dict] = {}
    for v_index, variation in enumerate(MOTIONS):
        progress.doing(f"first distance, camera moved {variation}")
        errors, lost = [], 0
        for k in progress.each(range(samples)):
            pallet = generate_pallet(list(book.recipes), seed=seed0 + 17 * k + 1000 * v_index, layers=2)
            wicket = top_layer_wickets(pallet)[int(rng.integers(len(top_layer_wickets(pallet))))]
            dx = rng.uniform(-60, 60) if "x" in variation else 0.0
            dy = rng.uniform(-40, 40) if "y" in variation else 0.0
            dz = rng.uniform(-50, 50) if "z" in variation else 0.0
            shadow = float(rng.uniform(0.2, 0.6)) if variation == "shadow" else 0.0
            renderer.nuisances = replace(nuisances, shadow=shadow)
            view = view_over(wicket.marker_center, FIRST_DISTANCE_MM + dz, (dx, dy, 0.0))
            result = renderer.render(pallet, view, seed=k)
            truth = next(t for t in result.truth["wickets"] if t["index"] == wicket.index)
            search = find_wickets(result.image, camera, book)
            match = [w for w in search.wickets if np.linalg.norm(w.marker.center_mm - truth["marker_center_mm"]) < 30]
            if not match:
                lost += 1
                continue
            for pin, pin_truth in zip(match[0].pins, truth["pins"], strict=True):
                errors.append(pin.top_center_mm - np.array(pin_truth["top_center_mm"]))
        results[variation] = {
            "pins": len(errors),
            "wickets_lost": lost,
            "top": _summary(errors) if len(errors) > 1 else None,
        }
    return results


def _close_up_errors(
    camera, recipe, renderer: Renderer, nuisances: Nuisances, theta: float, variation: str, samples: int, seed0: int
) -> dict:
    """Errors of the pins measured in close-ups of one tilt, the camera moved as `variation` says."""
    rng = np.random.default_rng(seed0)
    top, grip, tilt, thesis_top, thesis_grip, thesis_tilt = [], [], [], [], [], []
    lost = wrong = 0
    progress.doing(f"close-ups at {theta:g} deg, camera moved {variation}")
    for k in progress.each(range(samples)):
        pallet = generate_pallet([recipe], seed=seed0 + 31 * k + int(theta), layers=1)
        wicket = top_layer_wickets(pallet)[int(rng.integers(len(pallet.wickets)))]
        side = 1 if rng.random() < 0.5 else -1
        pallet = with_pin_tilt(pallet, wicket.index, side, theta, rng.uniform(0, 2 * math.pi))
        pin = next(w for w in pallet.wickets if w.index == wicket.index).pins[0 if side > 0 else 1]
        dx = rng.uniform(-20, 20) if "x" in variation else 0.0
        dy = rng.uniform(-20, 20) if "y" in variation else 0.0
        dz = rng.uniform(-20, 20) if "z" in variation else 0.0
        renderer.nuisances = replace(
            nuisances, shadow=float(rng.uniform(0.2, 0.6)) if variation == "shadow" else nuisances.shadow
        )
        result = renderer.render(pallet, view_over(pin.top_center, SECOND_DISTANCE_MM + dz, (dx, dy, 0.0)), seed=k)
        truth = next(t for t in result.truth["wickets"] if t["index"] == wicket.index)["pins"][0 if side > 0 else 1]
        found = measure_pins(result.image, camera, recipe.pin)
        if not found:
            lost += 1
            continue
        p = min(found, key=lambda m: float(np.linalg.norm(m.top_center_mm - truth["top_center_mm"])))
        if np.linalg.norm(p.top_center_mm - truth["top_center_mm"]) > WRONG_MM:
            wrong += 1
            continue
        top.append(p.top_center_mm - truth["top_center_mm"])
        grip.append(p.grip_point_mm - truth["grip_point_mm"])
        tilt.append(np.array([p.theta_deg - truth["theta_deg"]]))
        thesis_top.append(p.thesis.top_center_mm - truth["top_center_mm"])
        thesis_grip.append(p.thesis.grip_point_mm - truth["grip_point_mm"])
        thesis_tilt.append(np.array([p.thesis.theta_deg - truth["theta_deg"]]))
    if len(top) < 2:
        return {
            "pins": len(top),
            "lost": lost,
            "wrong": wrong,
            "top": None,
            "grip": None,
            "theta": None,
            "thesis_model": None,
        }
    return {
        "pins": len(top),
        "lost": lost,
        "wrong": wrong,
        "top": _summary(top),
        "grip": _summary(grip),
        "theta": _summary(tilt)["x"],
        "thesis_model": {
            "top": _summary(thesis_top),
            "grip": _summary(thesis_grip),
            "theta": _summary(thesis_tilt)["x"],
        },
    }


def second_distance(samples: int, nuisances: Nuisances, seed0: int, ideal: bool = False) -> dict:
    """Per tilt, the pin anywhere within +-20 mm of the image centre and +-20 mm in distance."""
    camera = load_camera(CLOSE_CAMERA)
    recipe = load_recipes(SHIPPED_RECIPES).by_name("s4-medium")
    renderer = Renderer(true_camera(camera, seed0, ideal), CLOSE_OPTICS, nuisances)
    results = {}
    for theta in THETAS_DEG:
        row = _close_up_errors(camera, recipe, renderer, nuisances, theta, "xyz", samples, seed0 + int(theta) * 1000)
        row["thesis_tables"] = {
            "top_4.5sigma": THESIS_TOP.get(int(theta)),
            "grip_4.5sigma": THESIS_GRIP.get(int(theta)),
            "theta_max_error": THESIS_THETA_MAX.get(int(theta)),
        }
        results[f"{theta:g}"] = row
    return results


def second_distance_motions(samples: int, nuisances: Nuisances, seed0: int, ideal: bool = False) -> dict:
    """The thesis' test 4: one tilt (28 deg), the camera moved in z, x, xy, xyz (+-20 mm) and under shadow."""
    camera = load_camera(CLOSE_CAMERA)
    recipe = load_recipes(SHIPPED_RECIPES).by_name("s4-medium")
    renderer = Renderer(true_camera(camera, seed0, ideal), CLOSE_OPTICS, nuisances)
    return {
        variation: _close_up_errors(
            camera, recipe, renderer, nuisances, MOTION_TILT_DEG, variation, samples, seed0 + 7919 * index
        )
        for index, variation in enumerate(MOTIONS)
    }


def steep_variants(samples: int, nuisances: Nuisances, seed0: int, names: list[str], ideal: bool = False) -> dict:
    """Per appearance and steep tilt, the test-5 close-ups (the same scenes for every appearance)."""
    camera = load_camera(CLOSE_CAMERA)
    recipe = load_recipes(SHIPPED_RECIPES).by_name("s4-medium")
    results: dict[str, dict] = {}
    for name in names:
        renderer = Renderer(true_camera(camera, seed0, ideal), CLOSE_OPTICS, nuisances, APPEARANCES[name])
        results[name] = {
            f"{theta:g}": _close_up_errors(
                camera, recipe, renderer, nuisances, theta, "xyz", samples, seed0 + int(theta) * 1000
            )
            for theta in STEEP_THETAS_DEG
        }
    return results


def _spread(summary: dict | None, axes: str) -> list[str]:
    """4.5 sigma and max for each axis, or dashes where too few pins were measured."""
    return [mm(summary[a][k]) for a in axes for k in ("4.5sigma", "max")] if summary else ["-"] * (2 * len(axes))


def _variant_table(data: dict) -> str:
    header = ["appearance", "theta", "pins", "lost / wrong", "grip 4.5σ x/y/z", "top 4.5σ x/y/z", "theta max (deg)"]
    rows = []
    for name, by_theta in data.items():
        for theta, r in by_theta.items():
            spreads = (
                [" / ".join(mm(r[part][a]["4.5sigma"]) for a in "xyz") for part in ("grip", "top")]
                + [mm(r["theta"]["max"])]
                if r["top"]
                else ["-"] * 3
            )
            rows.append(
                [name, theta, f"{r['pins']} of {r['pins'] + r['lost'] + r['wrong']}", f"{r['lost']} / {r['wrong']}"]
                + spreads
            )
    return markdown(header, rows)


def tables(report: dict) -> str:
    parts = []
    for setting, data in report.items():
        parts.append(f"### {setting.capitalize()} nuisances\n")
        if "steep_variants" in data:
            parts.append(
                "Second capture distance, steep pins in every renderer appearance: 300 +- 20 mm, the pin anywhere "
                "within +-20 mm of the image centre. 4.5 sigma, mm.\n"
            )
            parts.append(_variant_table(data["steep_variants"]) + "\n")
            continue
        parts.append(
            "First capture distance (about 650 mm, 8 mm lens, f/11; camera moved in z +-50, x +-60, y +-40 mm, and "
            "under a shadow band). "
            "Pin top, mm. Thesis Table 5.8, max 4.5 sigma: " + " / ".join(mm(THESIS_FIRST[a]) for a in "xyz") + ".\n"
        )
        header = ["moved", "pins", "wickets not complete"] + [f"{a} {k}" for a in "xyz" for k in ("4.5σ", "max")]
        parts.append(
            markdown(
                header,
                [
                    [v, str(r["pins"]), str(r["wickets_lost"])] + _spread(r["top"], "xyz")
                    for v, r in data["first_distance"].items()
                ],
            )
        )
        parts.append(
            f"\nSecond capture distance, thesis test 4: pin tilted {MOTION_TILT_DEG:g} deg, camera at 300 mm moved "
            "+-20 mm. Gripping point, mm; theta, deg.\n"
        )
        header = (
            ["moved", "pins", "lost / wrong"]
            + [f"grip {a} {k}" for a in "xyz" for k in ("4.5σ", "max")]
            + ["theta 4.5σ", "theta max"]
        )
        rows = [
            [v, str(r["pins"]), f"{r['lost']} / {r['wrong']}"]
            + _spread(r["grip"], "xyz")
            + _spread({"v": r["theta"]} if r["theta"] else None, "v")
            for v, r in data["second_distance_motions"].items()
        ]
        parts.append(markdown(header, rows))
        parts.append(
            "\nSecond capture distance, thesis test 5: 300 +- 20 mm, the pin anywhere within +-20 mm of the image "
            "centre. 4.5 sigma; "
            "thesis Table 5.13 (gripping point, with error correction) alongside, and the thesis' own scaling model "
            "run on the same images.\n"
        )
        header = [
            "theta",
            "pins",
            "lost / wrong",
            "top x",
            "top y",
            "top z",
            "grip x",
            "grip y",
            "grip z",
            "theta (deg)",
            "thesis Table 5.13 grip x/y/z",
            "thesis model on these images, grip x/y/z",
        ]
        rows = []
        for theta, r in data["second_distance"].items():
            ref = r["thesis_tables"]["grip_4.5sigma"]
            measured = (
                [mm(r[part][a]["4.5sigma"]) for part in ("top", "grip") for a in "xyz"]
                + [mm(r["theta"]["4.5sigma"])]
                + [" / ".join(f"{r['thesis_model']['grip'][a]['4.5sigma']:.1f}" for a in "xyz")]
                if r["top"]
                else ["-"] * 8
            )
            rows.append(
                [theta, str(r["pins"]), f"{r['lost']} / {r['wrong']}"]
                + measured[:7]
                + [" / ".join(mm(v) for v in ref) if ref else "-"]
                + measured[7:]
            )
        parts.append(markdown(header, rows) + "\n")
    return "\n".join(parts)


def run(
    samples: int, seed: int, settings: str = "both", ideal: bool = False, variants: list[str] | None = None
) -> dict:
    """The three tests under each chosen nuisance setting; or, given appearances, the steep pins in each."""
    chosen = {"nominal": Nuisances(), "harsh": HARSH}
    if settings != "both":
        chosen = {settings: chosen[settings]}
    if variants:
        return {
            name: {"steep_variants": steep_variants(samples, nuisances, seed + 100_000, variants, ideal)}
            for name, nuisances in chosen.items()
        }
    return {
        name: {
            "first_distance": first_distance(samples, nuisances, seed, ideal),
            "second_distance_motions": second_distance_motions(samples, nuisances, seed + 30_000, ideal),
            "second_distance": second_distance(samples, nuisances, seed + 50_000, ideal),
        }
        for name, nuisances in chosen.items()
    }


def scenes(samples: int, settings: str = "both", variants: list[str] | None = None) -> int:
    """How many scenes `run` renders and measures."""
    per_setting = len(variants) * len(STEEP_THETAS_DEG) if variants else 2 * len(MOTIONS) + len(THETAS_DEG)
    return (2 if settings == "both" else 1) * per_setting * samples


def _appearances(text: str) -> list[str]:
    names = list(APPEARANCES) if text == "all" else text.split(",")
    unknown = [n for n in names if n not in APPEARANCES]
    if unknown:
        raise argparse.ArgumentTypeError(f"no renderer appearance {', '.join(unknown)}")
    return names


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=30, help="scenes per row of the tables (default 30)")
    parser.add_argument("--seed", type=int, default=SEED_BASE)
    parser.add_argument("--settings", choices=["nominal", "harsh", "both"], default="both")
    parser.add_argument(
        "--ideal", action="store_true", help="render with the camera file itself (no calibration error)"
    )
    parser.add_argument(
        "--variants",
        type=_appearances,
        help=f"steep pins only, in these renderer appearances: 'all' or names from {', '.join(APPEARANCES)}",
    )
    parser.add_argument("--json", action="store_true")
    progress.add_log_option(parser, LOG_FILE)
    args = parser.parse_args(argv)
    total = scenes(args.samples, args.settings, args.variants)
    with progress.shown("bench accuracy", total, "scenes", args.log, Path(LOG_FILE)):
        report = run(args.samples, args.seed, args.settings, args.ideal, args.variants)
    print(json.dumps(report, indent=1) if args.json else tables(report))
    return 0
