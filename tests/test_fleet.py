"""The fleet's files in deploy/: Prometheus scrapes every cell with a `cell` label, and the Grafana dashboard
groups by it, names states, alarms and safety modes as the code numbers them, and reads each cell's
state, picks by result, cycle times and alarms (tests/test_daemon.py checks its metrics are exported)."""

from __future__ import annotations

import yaml

from cell.alarms import ALARM_CODES
from drivers.plc_interface import State
from drivers.ur_interface import SafetyMode
from tests.fleet_queries import dashboard, metric_names, queries
from tests.sims import ROOT


def _panel(title: str) -> dict:
    (panel,) = [p for p in dashboard()["panels"] if p["title"] == title]
    return panel


def _mapped(panel: dict) -> dict[int, str]:
    (mapping,) = panel["fieldConfig"]["defaults"]["mappings"]
    return {int(value): shown["text"] for value, shown in mapping["options"].items()}


def test_prometheus_scrapes_each_cell_at_its_metrics_with_a_cell_label() -> None:
    config = yaml.safe_load((ROOT / "deploy" / "prometheus.yml").read_text())
    (job,) = config["scrape_configs"]
    assert job["metrics_path"] == "/metrics"
    targets = job["static_configs"]
    assert len(targets) >= 2 and all(t["targets"][0].endswith(":8470") and t["labels"]["cell"] for t in targets)
    assert len({t["labels"]["cell"] for t in targets}) == len(targets)


def test_every_query_selects_the_cells_chosen_and_the_cell_variable_lists_them() -> None:
    for expression in queries():
        if not expression.startswith("label_values"):
            assert all(f'{name}{{cell=~"$cell"}}' in expression for name in metric_names(expression)), expression
    (cell,) = [v for v in dashboard()["templating"]["list"] if v["name"] == "cell"]
    assert cell["query"]["query"] == "label_values(wicket_cell_state, cell)" and cell["multi"] and cell["includeAll"]


def test_the_panels_a_line_engineer_asks_for_are_there() -> None:
    reads = {p["title"]: set().union(*(metric_names(t["expr"]) for t in p["targets"])) for p in dashboard()["panels"]}
    assert reads["PackML state"] == {"wicket_cell_state"}
    assert reads["Picks by result (in the range)"] == {"wicket_cell_picks_total"}
    assert "by (cell, result)" in _panel("Picks by result (in the range)")["targets"][0]["expr"]
    assert reads["Cycle time per delivered wicket"] == {"wicket_cell_cycle_seconds_bucket"}
    assert reads["Alarm shown to the PLC"] == {"wicket_cell_alarm"}


def test_states_alarms_and_safety_modes_are_named_as_the_code_numbers_them() -> None:
    assert _mapped(_panel("PackML state")) == {int(s): s.name.title() for s in State}
    alarms = _mapped(_panel("Alarm shown to the PLC"))
    assert alarms == {0: "none", **{code: error.__name__ for error, code in ALARM_CODES.items()}}
    assert _mapped(_panel("Robot safety mode")) == {int(m): m.name.lower().replace("_", " ") for m in SafetyMode}
