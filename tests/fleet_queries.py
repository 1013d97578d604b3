"""The metric names that deploy/grafana-dashboard.json's queries read (tests/test_daemon.py checks them against
what a daemon on the twin exports; tests/test_fleet.py checks the dashboard's shape)."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from typing import Any

from tests.sims import ROOT

DASHBOARD = ROOT / "deploy" / "grafana-dashboard.json"


def dashboard() -> dict[str, Any]:
    return json.loads(DASHBOARD.read_text(encoding="utf-8"))


def queries() -> Iterator[str]:
    """Every PromQL expression: the panels' targets and the template variables' queries."""
    board = dashboard()
    for panel in board["panels"]:
        for target in panel["targets"]:
            yield target["expr"]
    for variable in board["templating"]["list"]:
        if variable["type"] == "query":
            yield variable["query"]["query"]


def metric_names(expression: str) -> set[str]:
    """The series an expression selects (every name of the project's own: wicket_cell_...)."""
    return set(re.findall(r"\b(wicket_cell_[a-z_]+)\b", expression))
