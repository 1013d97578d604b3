"""`wicket-cell bench all` writes the benchmark document itself: every section as its bench printed it,
under the command that reproduces it, with the commit and the machine."""

from __future__ import annotations

import subprocess
import sys

from tests.sims import ROOT, require_private_namespace


def bench_all(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cell.cli", "bench", "all", *argv], cwd=ROOT, capture_output=True, text=True, timeout=600
    )


def test_bench_all_writes_each_benchs_tables_under_its_command_with_the_commit_and_machine(tmp_path) -> None:
    require_private_namespace()
    out = tmp_path / "benchmarks.md"
    done = bench_all("--quick", "--only", "assignment,plc", "--out", str(out))
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    text = out.read_text()
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    assert text.startswith("# Benchmarks\n\nWritten by `wicket-cell bench all` --quick (a smoke run")
    assert f"on commit {head.stdout.strip()}" in text and " cores, " in text
    assert "## Pin assignment: `wicket-cell bench assignment`" in text and "Wrong in total: **" in text
    plc = text.split("## PLC round trips: `wicket-cell bench plc`")[1]
    assert "|---|" in plc  # the PLC bench's own table
    assert "## Accuracy" not in text  # only what was asked


def test_bench_all_refuses_an_unknown_bench() -> None:
    done = bench_all("--only", "plc,nope")
    assert done.returncode == 2 and "unknown bench nope; expected some of cell, accuracy, assignment" in done.stderr
