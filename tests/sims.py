"""Simulators for tests, in processes of their own, each on its own loopback address or port."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import yaml

from simulators import netns
from simulators.cell.twin import HOST, TWIN_CONTROL_PORT
from simulators.control import SimulatorControl
from simulators.harness.run import twin_config_with
from simulators.process import simulator
from simulators.process import ur_simulator as start_simulator
from simulators.ur.control import URControl

ROOT = Path(__file__).resolve().parents[1]
TWIN_GROUP = "twin"
ON_THE_TWIN = pytest.mark.xdist_group(
    TWIN_GROUP
)  # a module that runs the whole twin and a cell: one such module at a time (tests/conftest.py)
_ADDRESSES = itertools.count()
_PORTS = itertools.count(15100 + os.getpid() % 200 * 20)


def next_address() -> str:
    """A loopback address that no other simulator of this test run serves on, nor one of another test
    process running beside it (its second byte is this process's)."""
    n = next(_ADDRESSES)
    return f"127.{1 + os.getpid() % 250}.{1 + n // 250}.{n % 250 + 2}"


@contextmanager
def ur_simulator(*args: str, speedup: float = 10.0) -> Iterator[tuple[str, URControl]]:
    host = next_address()
    with start_simulator(host, *args, speedup=speedup) as control:
        yield host, control


@contextmanager
def plc_simulator(*args: str) -> Iterator[tuple[int, SimulatorControl]]:
    """The PLC simulator on 127.0.0.1 and ports of its own: (Modbus port, control client)."""
    port, control_port = next(_PORTS), next(_PORTS)
    with simulator("plc", "--host", "127.0.0.1", "--port", str(port), "--control-port", str(control_port), *args):
        control = SimulatorControl("127.0.0.1", control_port)
        try:
            yield port, control
        finally:
            control.close()


def require_private_namespace() -> None:
    """Skip the calling test where no private network namespace can be made here, but fail it under CI=true:
    on CI a skipped end-to-end test would let the run pass having tested nothing of the twin."""
    why = netns.available()
    if not why:
        return
    message = f"no private network namespace here ({why}): GigE Vision must not run in the machine's own"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(message + "; with CI=true that is a failure, not a skip")
    pytest.skip(message)


def run_privately(module: str, key: str, *args: str, timeout_s: float = 900.0, prefix: tuple[str, ...] = ()) -> dict:
    """Run `python -m module ARGS` in a private network namespace (see require_private_namespace), after
    `prefix` (a command that runs the rest, setpriv), and return the JSON object it printed last: the one
    starting with `{"key"`."""
    require_private_namespace()
    return _printed(netns.command([*prefix, sys.executable, "-m", module, *args]), key, timeout_s)


def run_apart(module: str, key: str, *args: str, timeout_s: float = 900.0) -> dict:
    """Run `python -m module ARGS` in a process of its own (no network namespace: it uses no network) and
    return the JSON object it printed last, the one starting with `{"key"`."""
    return _printed([sys.executable, "-m", module, *args], key, timeout_s)


def _printed(command: list[str], key: str, timeout_s: float) -> dict:
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-10000:]
    line = next(line for line in reversed(result.stdout.splitlines()) if line.startswith('{"' + key + '"'))
    return json.loads(line)


def wicket_cell(*args: str) -> subprocess.CompletedProcess[str]:
    """`wicket-cell ARGS` in a process of its own, from the repository's root."""
    return subprocess.run(
        [sys.executable, "-m", "cell.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=600
    )


def wicket_cell_json(*args: str) -> tuple[int, dict | None, str]:
    """`wicket-cell ARGS --json`: its exit code, the JSON object it printed (which may span lines, after lines
    of other output), and the end of its error output."""
    result = wicket_cell(*args, "--json")
    lines = result.stdout.splitlines()
    start = next((k for k, line in enumerate(lines) if line.startswith("{")), None)
    return result.returncode, json.loads("\n".join(lines[start:])) if start is not None else None, result.stderr[-3000:]


def twin_truth() -> dict:
    """What the running twin's control socket says is true now."""
    twin = SimulatorControl(HOST, TWIN_CONTROL_PORT)
    try:
        return twin.request("truth")
    finally:
        twin.close()


def twin_config(
    folder: Path, name: str = "cell.yaml", T_tool_camera: np.ndarray | None = None, **changes: object
) -> Path:
    """The twin's cell.yaml with these changes (dotted keys, section__key) and, if given, another hand-eye
    transform, written to `folder` with its files' paths made absolute."""
    sections: dict[str, dict] = {}
    top: dict[str, object] = {}
    if T_tool_camera is not None:
        hand_eye = folder / f"hand-eye-{Path(name).stem}.yaml"
        hand_eye.write_text(yaml.safe_dump({"T_tool_camera": np.asarray(T_tool_camera, dtype=float).tolist()}))
        top["hand_eye_file"] = str(hand_eye)
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        sections.setdefault(section, {})[key] = value
    return twin_config_with(folder / name, sections, top)
