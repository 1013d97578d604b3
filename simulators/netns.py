"""Private network namespaces for everything that speaks GigE Vision.

GigE Vision discovery broadcasts on every interface, so the camera simulator and its clients run
in a namespace holding only loopback (`unshare -n`), never in the machine's own.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path


def interfaces() -> list[str]:
    """The network interfaces of this process's namespace (/proc/net/dev is per namespace, /sys is not)."""
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    return sorted(line.split(":")[0].strip() for line in lines)


def private() -> bool:
    return interfaces() == ["lo"]


def command(argv: list[str]) -> list[str]:
    """`argv` run in a fresh namespace with only loopback, brought up."""
    return ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", *argv]


def available() -> str:
    """'' when private namespaces can be made here, else why not."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip (util-linux, iproute2) is not installed"
    probe = subprocess.run(command(["true"]), capture_output=True, text=True, timeout=30)
    return "" if probe.returncode == 0 else f"unshare -n failed: {probe.stderr.strip()}"


def rerun_privately(argv: list[str]) -> int:
    """Run this command line again inside a private namespace, and return its exit status."""
    return subprocess.run(command([sys.executable, "-m", "cell.cli", *argv])).returncode
