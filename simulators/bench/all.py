"""`wicket-cell bench all`: every bench on its documented seeds, written into docs/benchmarks.md.

Each bench's own tables and verdicts are what goes into the document, under the command that
reproduces them; nothing in it is typed by hand. The accuracy and cell benches run twice: in the
realistic world (the twin's commissioning errors drawn from the seeds, the default) and `--ideal`,
and a table says what the calibration errors cost. The document names the commit and the machine.
Runs in a private network namespace (the camera, cell, realtime and fault benches speak GigE Vision).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from simulators import netns
from simulators.bench import accuracy, cell
from simulators.bench.tables import markdown, mm

ROOT = Path(__file__).resolve().parents[2]
DOCUMENT = ROOT / "docs" / "benchmarks.md"
ACCURACY_SAMPLES = 20
CELL_SEEDS = "1000-1009"  # ten pallets in each world: the two runs take some 20 minutes


@dataclass(frozen=True)
class Section:
    """One bench as the document shows it: its title, the command that reproduces it, and how to run it."""

    name: str
    title: str
    command: str  # `wicket-cell ...`, as a reader types it
    run: Callable[[bool], str]  # quick -> the section's Markdown


def _printed(args: list[str]) -> str:
    """What `wicket-cell ARGS` prints (its tables and verdicts); a failing bench fails the whole run."""
    result = subprocess.run([sys.executable, "-m", "cell.cli", *args], cwd=ROOT, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"wicket-cell {' '.join(args)} failed ({result.returncode}): {result.stderr[-3000:]}")
    return result.stdout.strip()


def _printed_section(args: list[str], quick_args: list[str]) -> Callable[[bool], str]:
    return lambda quick: _printed(quick_args if quick else args)


def _accuracy(quick: bool) -> str:
    samples = 3 if quick else ACCURACY_SAMPLES
    real = accuracy.run(samples, accuracy.SEED_BASE)
    exact = accuracy.run(samples, accuracy.SEED_BASE, ideal=True)
    rows = []
    for theta, r in real["nominal"]["second_distance"].items():
        e = exact["nominal"]["second_distance"][theta]
        if r["grip"] and e["grip"]:
            rows.append(
                [theta]
                + [f"{mm(e['grip'][a]['4.5sigma'])} → {mm(r['grip'][a]['4.5sigma'])}" for a in "xyz"]
                + [f"{e['lost']} / {e['wrong']} → {r['lost']} / {r['wrong']}"]
            )
    cost = markdown(["theta", "grip x 4.5σ", "grip y 4.5σ", "grip z 4.5σ", "lost / wrong"], rows)
    return (
        "#### The realistic world (the camera's true intrinsics off its file)\n\n"
        + accuracy.tables(real)
        + "\n#### The ideal world (`--ideal`: rendered with the camera file itself)\n\n"
        + accuracy.tables(exact)
        + "\n#### What the calibration errors cost: second distance, nominal nuisances, ideal → realistic (mm)\n\n"
        + cost
    )


def _cell(quick: bool) -> str:
    seed_list = cell.seeds("1000-1001" if quick else CELL_SEEDS)
    worlds = {ideal: cell.run_bench(seed_list, "1", 10.0, 1800.0, ideal, each_seed=False) for ideal in (False, True)}
    real, exact = worlds[False]["totals"], worlds[True]["totals"]
    keys = [
        (
            "delivered of all wickets",
            lambda t: f"{t['delivered']} of {t['wickets']} ({t['delivered'] / max(t['wickets'], 1) * 100:.1f} %)",
        ),
        (
            "delivered of takeable",
            lambda t: f"{t['delivered']} of {t['takeable']} ({t['delivered_share'] * 100:.1f} %)",
        ),
        ("missed within the margin", lambda t: str(t["missed_within_margin"])),
        ("one-pin / wrong-wicket grips", lambda t: f"{t['single_pin_grips']} / {t['wrong_wicket_grips']}"),
        ("dropped", lambda t: str(t["dropped"])),
        ("touches / zone lies", lambda t: f"{t['touches']} / {t['zone_violations']}"),
        ("captures per delivered wicket", lambda t: f"{t['captures_per_delivered']:.2f}"),
        ("cycle median s (release to release)", lambda t: f"{t['cycle_median_s']:.1f}"),
    ]
    cost = markdown(["figure", "ideal", "realistic"], [[name, show(exact), show(real)] for name, show in keys])
    return (
        "#### The realistic world (commissioning errors drawn from each seed)\n\n"
        + cell.tables(worlds[False])
        + "\n\n#### The ideal world (`--ideal`)\n\n"
        + cell.tables(worlds[True])
        + "\n\n#### What the calibration errors cost\n\n"
        + cost
    )


SECTIONS = (  # what the verdicts rest on first: a run cut short keeps those
    Section("cell", "The cell on the twin", f"wicket-cell bench cell --seeds {CELL_SEEDS} [--ideal]", _cell),
    Section(
        "accuracy",
        "Accuracy of the pin measurement",
        f"wicket-cell bench accuracy --samples {ACCURACY_SAMPLES} [--ideal]",
        _accuracy,
    ),
    Section(
        "assignment",
        "Pin assignment",
        "wicket-cell bench assignment",
        _printed_section(
            ["bench", "assignment"], ["bench", "assignment", "--pallets", "20", "--adversarial", "5", "--beyond", "4"]
        ),
    ),
    Section(
        "vision",
        "Speed of the vision",
        "wicket-cell bench vision --frames 10 --repeats 3",
        _printed_section(
            ["bench", "vision", "--frames", "10", "--repeats", "3"],
            ["bench", "vision", "--frames", "2", "--repeats", "1"],
        ),
    ),
    Section(
        "robot",
        "Robot command round trips",
        "wicket-cell bench robot --samples 500",
        _printed_section(["bench", "robot", "--samples", "500"], ["bench", "robot", "--samples", "20"]),
    ),
    Section(
        "plc",
        "PLC round trips",
        "wicket-cell bench plc",
        _printed_section(["bench", "plc"], ["bench", "plc", "--samples", "50"]),
    ),
    Section(
        "camera",
        "Camera: trigger to numpy over GigE Vision",
        "wicket-cell bench camera --frames 300",
        _printed_section(["bench", "camera", "--frames", "300"], ["bench", "camera", "--frames", "5"]),
    ),
    Section(
        "image-distance",
        "Image distance from motion",
        "wicket-cell bench image-distance --seeds 100",
        _printed_section(["bench", "image-distance", "--seeds", "100"], ["bench", "image-distance", "--seeds", "3"]),
    ),
    Section(
        "realtime",
        "Real-time duties under load",
        "wicket-cell bench realtime --busy-cores 1",
        _printed_section(["bench", "realtime", "--busy-cores", "1"], ["bench", "realtime", "--busy-cores", "0"]),
    ),
    Section(
        "faults",
        "The daemon under faults: every fault in every phase",
        "wicket-cell bench faults --kills 0 --pallets 0",
        _printed_section(
            ["bench", "faults", "--kills", "0", "--pallets", "0"],
            ["bench", "faults", "--faults", "plc_silent", "--phases", "approach", "--kills", "0", "--pallets", "0"],
        ),
    ),
    Section(
        "accuracy-looks",
        "Steep pins in every renderer appearance",
        f"wicket-cell bench accuracy --samples {ACCURACY_SAMPLES} --settings nominal --ideal --variants all",
        _printed_section(
            [
                "bench",
                "accuracy",
                "--samples",
                str(ACCURACY_SAMPLES),
                "--settings",
                "nominal",
                "--ideal",
                "--variants",
                "all",
            ],
            ["bench", "accuracy", "--samples", "2", "--settings", "nominal", "--ideal", "--variants", "all"],
        ),
    ),
)


def machine() -> str:
    """The machine the figures come from: CPU, cores, memory, Python."""
    cpu = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        ),
        platform.processor() or "unknown CPU",
    )
    memory_kb = next(
        int(line.split()[1]) for line in Path("/proc/meminfo").read_text().splitlines() if line.startswith("MemTotal")
    )
    return f"{cpu}, {os.cpu_count()} cores, {memory_kb / 1024**2:.0f} GiB, Python {platform.python_version()}"


def commit(out: Path = DOCUMENT) -> str:
    """The commit the benches run on, and whether tracked files differ from it (the document being
    written, `out`, aside: it changes with every section)."""
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", f":(exclude){out.resolve()}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    name = head.stdout.strip() or "unknown (not a git checkout)"
    return name + (" with uncommitted changes" if dirty.stdout.strip() else "")


def document(parts: list[tuple[Section, str, float]], quick: bool, out: Path = DOCUMENT) -> str:
    """docs/benchmarks.md: the header (commit, machine, date), then every section as its bench printed it."""
    lines = [
        "# Benchmarks",
        "",
        "Written by `wicket-cell bench all`"
        + (" --quick (a smoke run: too few samples to judge by)" if quick else "")
        + f" on commit {commit(out)}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, on {machine()}.",
        "Every table and verdict below is what the bench printed; rerun the command above a section to check it.",
        "The benches' seeds are kept out of the tests' (tests/test_bench_seeds.py). Earlier runs, kept for the",
        "record: docs/benchmark-history.md.",
        "",
        "On a terminal, `bench cell`, `bench faults`, `bench accuracy` and `bench assignment` show one progress",
        "line on stderr instead of their log: the pallets, steps or scenes done of all, what is under way,",
        "the time elapsed and, where the units take about alike (not the fault bench's steps), about how",
        "long is left. Their log (JSON lines) goes to `--log FILE`, by default `bench-NAME.log` in the",
        "current folder (`bench faults`: in its `--logs DIR` where given), its path printed at the end.",
        "Elsewhere (a pipe, CI, `bench all`) the log stays on stderr, and goes to a file only where `--log`",
        "names one.",
        "",
    ]
    for section, text, seconds in parts:
        lines += [f"## {section.title}: `{section.command}`", "", f"({seconds / 60:.1f} min)", "", text, ""]
    return "\n".join(lines)


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    names = [s.name for s in SECTIONS]
    parser.add_argument(
        "--only", default=",".join(names), help=f"comma-separated, of {', '.join(names)} (default: all)"
    )
    parser.add_argument("--out", type=Path, default=DOCUMENT, help="the document to write (default docs/benchmarks.md)")
    parser.add_argument("--quick", action="store_true", help="a few samples of each: checks the run, not the figures")
    args = parser.parse_args(argv)
    chosen = args.only.split(",")
    unknown = sorted(set(chosen) - set(names))
    if unknown:
        parser.error(f"unknown bench {', '.join(unknown)}; expected some of {', '.join(names)}")
    rerun = netns.rerun_unless_private(parser, ["bench", "all", *argv], "bench all (the camera and the twin)")
    if rerun is not None:
        return rerun
    parts = []
    for section in SECTIONS:
        if section.name not in chosen:
            continue
        print(f"bench {section.name} ...", flush=True)
        started = time.monotonic()
        text = section.run(args.quick)
        parts.append((section, text, time.monotonic() - started))
        args.out.write_text(document(parts, args.quick, args.out))  # what is done so far survives a failure later
        print(f"bench {section.name}: {(time.monotonic() - started) / 60:.1f} min", flush=True)
    print(f"wrote {args.out}")
    return 0
