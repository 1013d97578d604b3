"""`wicket-cell run --config cell.yaml`: the cell controller as a long-running service.

It opens the journal and the folder of failed captures in the state folder, connects the devices,
resumes what the journal has open, and then works as the PLC commands. Health, status, metrics and
the operator's page are served over HTTP (cell.yaml `daemon.http`, loopback by default), and the
PackML tags over OPC UA where cell.yaml enables it (`daemon.opcua`, cell/opcua.py). Under systemd
(Type=notify) it says READY=1 once it serves, WATCHDOG=1 while its state machine takes the events
posted to it (a deadlocked machine is restarted), STOPPING=1 on the way out. SIGTERM (or Ctrl-C)
stops the cell safely: a PackML Stop (the motion in progress brakes; a wicket in the gripper stays
there and holds the next start), then it exits. Retention
prunes the journal and the images in the background. Logs are JSON lines on stderr, what a
library prints there included.
"""

from __future__ import annotations

import argparse
import re
import shutil
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType

import structlog

from cell.alarms import JournalError
from cell.config import HOST_PORT, CellConfig, Retention, load_cell
from cell.controller import CellController
from cell.devices import devices_of
from cell.images import ImageFolder
from cell.journal import Journal
from cell.logs import configure_logging, wrap_foreign_output
from cell.opcua import CellTags, PackMLServer
from cell.operator_page import RecentCaptures
from cell.packml import UnitController
from cell.status import CellStatus, StatusServer
from cell.systemd import notify, watchdog_interval_s
from drivers.plc_interface import State
from vision.errors import ConfigError

log = structlog.get_logger("cell.daemon")
TICK_S = 0.5
JOURNAL_FILE, IMAGES_FOLDER = "journal.sqlite", "failed-captures"
STOPPED_AT_REST = {State.STOPPED, State.ABORTED}  # a Stop is refused there: nothing moves to stop


def main(argv: list[str], prog: str) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, type=Path, help="the cell.yaml")
    parser.add_argument(
        "--state-dir", type=Path, help="journal and failed captures (default: cell.yaml daemon.state_dir)"
    )
    parser.add_argument(
        "--http",
        help="HOST:PORT of the operator's page, /health, /status, /metrics (default: cell.yaml daemon.http); "
        "port 0 picks one",
    )
    args = parser.parse_args(argv)
    configure_logging(json=True)
    wrap_foreign_output()
    config = load_cell(args.config)
    host, port = _address(args.http or config.file.daemon.http, args.config)
    state_dir = args.state_dir.resolve() if args.state_dir else config.state_dir
    return Daemon(config, state_dir, host, port).run()


def _address(text: str, source: Path) -> tuple[str, int]:
    match = re.fullmatch(HOST_PORT, text)
    if match is None or int(match.group(2)) > 65535:
        raise ConfigError(str(source), "daemon.http", f"expected HOST:PORT, got {text!r}")
    return match.group(1), int(match.group(2))


class Daemon:
    def __init__(self, config: CellConfig, state_dir: Path, host: str, port: int) -> None:
        self.config = config
        retention = config.file.daemon.retention
        self.journal = Journal(state_dir / JOURNAL_FILE, reserve_bytes=int(retention.journal_reserve_mb * 1e6))
        self.images = ImageFolder(state_dir / IMAGES_FOLDER)
        devices = devices_of(config)
        self.captures = RecentCaptures(devices.camera)  # the operator's page shows the last ones
        self.controller = CellController(
            config, devices, keep=self.captures.keep, journal=self.journal, images=self.images
        )
        self.status = CellStatus(self.controller, self.journal, self.images, retention.min_free_mb, self.captures)
        self.server = StatusServer(self.status, host, port)  # bound now: an address in use fails before anything moves
        opcua = config.file.daemon.opcua
        self.opcua = PackMLServer(opcua, config.path, CellTags(self.status)) if opcua.enabled else None
        if self.opcua is not None:
            self.opcua.start()  # bound now too
        self.stopping = threading.Event()

    def run(self) -> int:
        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, self._on_signal)
        self.journal.event("daemon", detail="starting")
        self.controller.open()
        self.server.start()
        pruner = threading.Thread(target=self._prune_until_stopped, name="cell-retention", daemon=True)
        pruner.start()
        notify("READY=1", f"STATUS=serving on {self.server.address}")
        log.info("daemon_ready", status=f"http://{self.server.address}/status", journal=str(self.journal.path))
        self._watch()
        notify("STOPPING=1")
        try:
            self._stop_safely()
        finally:  # the journal and the status server are closed even when a device failed to let go
            pruner.join(timeout=5)
            if self.opcua is not None:
                self.opcua.close()
            self.server.close()
            self.journal.event("daemon", detail="stopped")
            self.journal.close()
            log.info("daemon_stopped")
        return 0

    def _on_signal(self, signum: int, _: FrameType | None) -> None:
        log.info("daemon_signal", signal=signal.Signals(signum).name)
        self.stopping.set()

    def _watch(self) -> None:
        """Until a signal: the watchdog fed while the state machine makes progress."""
        feed_watchdog(self.controller.unit, self.stopping, watchdog_interval_s(), self.status.health)

    def _stop_safely(self) -> None:
        unit = self.controller.unit
        if unit.current not in STOPPED_AT_REST:
            unit.command("stop", None)
            if not unit.wait_for(State.STOPPED, self.config.file.daemon.stop_timeout_s):
                log.error("daemon_stop_timed_out", state=unit.current.name)
        self.controller.close()

    def _prune_until_stopped(self) -> None:
        retention = self.config.file.daemon.retention
        while True:
            prune(self.journal, self.images, retention)
            if self.stopping.wait(retention.prune_every_s):
                return


def feed_watchdog(
    unit: UnitController,
    stopping: threading.Event,
    interval_s: float | None,
    health: Callable[[], tuple[bool, list[str]]],
    tick_s: float = TICK_S,
) -> None:
    """Until `stopping`: a ping to the state machine each tick, and WATCHDOG=1 each interval in which it took
    one posted since the last feed. A thread merely alive is not enough: one deadlocked in an event never
    takes the next, the feeding stops, and systemd restarts the daemon after WatchdogSec (the journal
    resumes the pallet). The STATUS line says the state and any health problem."""
    fed = time.monotonic()
    while not stopping.wait(tick_s):
        unit.ping()
        if interval_s is not None and time.monotonic() - fed >= interval_s and unit.answered_since(fed):
            ok, problems = health()
            notify("WATCHDOG=1", f"STATUS={unit.current.name}" + ("" if ok else f": {'; '.join(problems)}"))
            fed = time.monotonic()


def prune(journal: Journal, images: ImageFolder, retention: Retention) -> None:
    """Keep the journal and the failed captures within their caps; a failure is logged, the cell goes on."""
    age_s = retention.max_age_days * 86400.0
    try:
        pallets = journal.prune(age_s, int(retention.journal_max_mb * 1e6))
        files = images.prune(age_s, int(retention.images_max_mb * 1e6))
    except (JournalError, OSError) as error:
        log.error("prune_failed", error=str(error))
        return
    if pallets or files:
        log.info(
            "pruned",
            pallets=pallets,
            images=files,
            journal_bytes=journal.size_bytes(),
            images_bytes=images.size_bytes(),
        )
    free_mb = shutil.disk_usage(journal.path.parent).free / 1e6
    if free_mb < retention.min_free_mb:
        log.warning(
            "disk_low", free_mb=round(free_mb, 1), min_free_mb=retention.min_free_mb, where=str(journal.path.parent)
        )
