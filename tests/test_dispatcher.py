"""The dispatcher stays lazy: `wicket-cell --help` must not import OpenCV, ur-rtde or Aravis.

The layers between the packages are import-linter's contracts in pyproject.toml (`lint-imports`, run by
`make test`).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DISPATCHER = ROOT / "cell" / "cli" / "__init__.py"


def test_dispatcher_imports_subcommands_lazily() -> None:
    """The dispatcher names modules as strings and imports none of them at module level."""
    tree = ast.parse(DISPATCHER.read_text(encoding="utf-8"))
    top_level = {
        alias.name.split(".")[0]
        for node in tree.body
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for alias in (node.names if isinstance(node, ast.Import) else [ast.alias(name=node.module or "")])
    }
    assert not top_level & {"simulators", "drivers", "vision"}
