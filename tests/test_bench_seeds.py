"""The benches' seeds are their figures' own: no test runs a bench's scenes, so a figure was never tuned to pass."""

from __future__ import annotations

import re

from simulators.bench import accuracy, assignment, cell, faults, image_distance, realtime, speed
from tests.sims import ROOT

LONG_RUN_PALLETS = 10  # the fault bench's long run takes the seeds after its own, one per pallet

BENCH_SEEDS: dict[str, range] = {
    "cell": range(cell.seeds(cell.DEFAULT_SEEDS)[0], cell.seeds(cell.DEFAULT_SEEDS)[-1] + 1),
    "accuracy": range(accuracy.SEED_BASE, accuracy.SEED_BASE + 200_000),
    "assignment": range(assignment.SEED_BASE, assignment.SEED_BASE + 2_000),
    "vision": range(speed.SEED_BASE, speed.SEED_BASE + 10_000),
    "image-distance": range(image_distance.SEED_BASE, image_distance.SEED_BASE + 1_000),
    "realtime": range(realtime.DEFAULT_SEED, realtime.DEFAULT_SEED + 1),
    "faults": range(faults.FAULT_SEED, faults.FAULT_SEED + LONG_RUN_PALLETS + 1),
}
# How tests name a seed: seed=N, "--seed", "N", "--seeds", "N" or "N-M", SEED = "N", and the benches' own constants.
PATTERNS = (
    r"\bseed0?\s*=\s*(\d[\d_]*)",
    r'"--seeds?",\s*"(\d+)(?:-(\d+))?"',
    r'\bSEED\w*\s*(?:,\s*\w+\s*)*=\s*"?(\d[\d_]*)',
)
BENCH_CONSTANTS = re.compile(
    r"\b(?:assignment|accuracy|speed|image_distance|realtime|cell)\.(SEED_BASE|DEFAULT_SEEDS?)\b"
)


def seeds_in(text: str) -> set[int]:
    found: set[int] = set()
    for pattern in PATTERNS:
        for match in re.finditer(pattern, text):
            first, *rest = (g for g in match.groups() if g)
            last = rest[0] if rest else first
            found |= set(range(int(first.replace("_", "")), int(last.replace("_", "")) + 1))
    return found


def test_the_seed_finder_sees_how_tests_write_seeds() -> None:
    text = 'generate_pallet(r, seed=31)\n["--seeds", "1003-1005"]\nSEED, PALLET = "24", "1"\nrun(seed0=7_000)'
    assert seeds_in(text) == {31, 1003, 1004, 1005, 24, 7000}


def test_no_test_uses_a_benchs_seeds() -> None:
    clashes = []
    for path in sorted((ROOT / "tests").glob("*.py")):
        if path.name == "test_bench_seeds.py":
            continue
        text = path.read_text()
        clashes += [f"{path.name}: uses {m.group(0)}" for m in BENCH_CONSTANTS.finditer(text)]
        for seed in seeds_in(text):
            clashes += [f"{path.name}: seed {seed} is bench {name}'s" for name, r in BENCH_SEEDS.items() if seed in r]
    assert not clashes, clashes
