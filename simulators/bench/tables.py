"""Benchmark tables as Markdown: what a command prints is what docs/benchmarks.md records."""

from __future__ import annotations


def markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def mm(value: float) -> str:
    return f"{value:.2f}"
