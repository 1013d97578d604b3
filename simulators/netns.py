"""Private network namespaces for everything that speaks GigE Vision.

GigE Vision discovery broadcasts on every interface, so the camera simulator and its clients run
in a namespace holding only loopback (`unshare -n`), never in the machine's own. The namespace has
a private mount namespace too (`-m`), so a test may mount a small file system (a full disk) that
nothing outside sees.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

PRIVATE_MOUNTS = "WICKET_CELL_PRIVATE_MOUNTS"  # set by `command` inside the namespaces it makes


def interfaces() -> list[str]:
    """The network interfaces of this process's namespace (/proc/net/dev is per namespace, /sys is not)."""
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    return sorted(line.split(":")[0].strip() for line in lines)


def private() -> bool:
    return interfaces() == ["lo"]


def command(argv: list[str]) -> list[str]:
    """`argv` run in a fresh network namespace with only loopback, brought up, and its own mounts."""
    return ["unshare", "-n", "-m", "sh", "-c", f'ip link set lo up && {PRIVATE_MOUNTS}=1 exec "$@"', "sh", *argv]


def private_mounts() -> bool:
    """Whether this process runs in the mount namespace `command` made (a mount here is seen by no process outside)."""
    return os.environ.get(PRIVATE_MOUNTS) == "1" and private()


def available() -> str:
    """'' when private namespaces can be made here, else why not."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip (util-linux, iproute2) is not installed"
    probe = subprocess.run(command(["true"]), capture_output=True, text=True, timeout=30)
    return "" if probe.returncode == 0 else f"unshare -n -m failed: {probe.stderr.strip()}"


def rerun_unless_private(parser: argparse.ArgumentParser, argv: list[str], needs: str) -> int | None:
    """None where this process runs in a private namespace already; else run the command line `argv`
    (`wicket-cell ARGV`) again inside one and return its exit status, or stop with the parser's
    error saying why none can be made (`needs`: what needs it, for that message)."""
    if private():
        return None
    why = available()
    if why:
        parser.error(f"{needs} needs a private network namespace: {why}")
    return subprocess.run(command([sys.executable, "-m", "cell.cli", *argv])).returncode
