"""Health, status and metrics of the running cell over HTTP (`wicket-cell run` serves them).

- `GET /health`: 200 with {"ok": true} while the state machine runs and the PLC link is up, else 503
  with what is wrong (for a load balancer, a supervisor, a person's curl).
- `GET /status`: state, mode, alarm, counters, the last cycle, the robot's safety, the PLC heartbeat
  age, the journal's and failed captures' size, free disk (JSON; `wicket-cell status` prints it).
- `GET /metrics`: the same as Prometheus metrics, with the cycle-time and captures-per-wicket
  histograms and the picks by result.
- `GET /`: the operator's page, and what it polls: `/pallet` (the open pallet's map), `/captures` (the
  last captures; each at `/captures/ID.jpg`, drawn in), `/images/PATH` (a saved failed capture, the
  close-up of a wicket left), `/cycles` (the latest cycle times). cell/operator_page.py reads them.

The server answers GET only: nothing here commands the cell (commands belong to the line's PLC).
"""

from __future__ import annotations

import json
import math
import shutil
import threading
import time
from collections import deque
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import unquote

import structlog
from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, Counter, Gauge, Histogram, generate_latest

from cell.alarms import ALARM_ACTIONS, alarm_name
from cell.controller import CellController
from cell.images import ImageFolder
from cell.journal import Journal
from cell.operator_page import RecentCaptures, page_html, pallet_map
from cell.packml import UnitController
from cell.results import PickResult
from drivers.plc_interface import State
from drivers.ur_interface import SafetyMode

log = structlog.get_logger("cell.status")
CYCLE_BUCKETS_S = (4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0, 60.0)
CAPTURE_BUCKETS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 15.0)
RECENT_STATES = 12  # the states the page lists, newest last: a Reset, a Start and a pallet's end fit
CYCLES_KEPT = 200  # the delivered cycles the page plots: a shift's last hour or so, in bounded memory
JPEG, PNG = "image/jpeg", "image/png"


class CellStatus:
    """What the cell reports of itself: the status document and the Prometheus registry, read live."""

    def __init__(
        self,
        controller: CellController,
        journal: Journal | None,
        images: ImageFolder | None,
        min_free_mb: float,
        last_captures: RecentCaptures | None = None,
    ) -> None:
        """`last_captures`: the last captures, when the controller hands them over (its `keep` hook)."""
        self.controller = controller
        self.journal = journal
        self.images = images
        self.min_free_mb = min_free_mb
        self.last_captures = last_captures
        self.started = time.time()
        self.counts = {"delivered": 0, "skipped": 0, "failed": 0}
        self.cycles: deque[dict[str, Any]] = deque(maxlen=CYCLES_KEPT)  # the delivered wickets' cycles, oldest first
        self.registry = CollectorRegistry()
        r = self.registry
        self.cycle_s = Histogram(
            "wicket_cell_cycle_seconds",
            "A delivered wicket's own cycle, first close-up to transit height",
            buckets=CYCLE_BUCKETS_S,
            registry=r,
        )
        self.picks = Counter("wicket_cell_picks", "Picks by result", ["result"], registry=r)
        self.captures = Histogram(
            "wicket_cell_captures_per_wicket", "Captures per wicket dealt with", buckets=CAPTURE_BUCKETS, registry=r
        )
        for kind in self.counts:
            self.picks.labels(kind)  # every result shown from the start, at 0
        gauges: dict[str, tuple[str, Callable[[], float]]] = {
            "wicket_cell_state": ("PackML state (ISA-TR88 number)", lambda: float(self.unit.current)),
            "wicket_cell_mode": ("PackML mode (1 Production, 2 Maintenance, 3 Manual)", lambda: float(self.unit.mode)),
            "wicket_cell_alarm": ("The alarm code shown to the PLC (0: none)", lambda: float(self.unit.alarm)),
            "wicket_cell_plc_heartbeat_age_seconds": (
                "Since the PLC's heartbeat last changed",
                controller.plc.heartbeat_age_s,
            ),
            "wicket_cell_robot_safety_mode": (
                "The UR controller's safety mode (1 normal, 3 protective stop, 6 system e-stop, 7 robot e-stop)",
                self._safety_mode,
            ),
            "wicket_cell_journal_bytes": (
                "The journal file and its log",
                lambda: float(journal.size_bytes()) if journal else 0.0,
            ),
            "wicket_cell_failed_captures_bytes": (
                "The saved failed captures",
                lambda: float(images.size_bytes()) if images else 0.0,
            ),
            "wicket_cell_disk_free_bytes": ("Free space where the journal is", self._free_bytes),
        }
        for name, (documentation, read) in gauges.items():
            Gauge(name, documentation, registry=r).set_function(read)
        controller.on_result = self.observe

    @property
    def unit(self) -> UnitController:
        return self.controller.unit

    def observe(self, result: PickResult) -> None:
        """Each result the controller records."""
        kind = str(result.outcome.kind) if result.outcome is not None else "under way"
        self.counts[kind] = self.counts.get(kind, 0) + 1
        self.picks.labels(kind).inc()
        self.captures.observe(result.captures)
        if kind == "delivered":
            cycle_s = result.ended_s - result.started_s
            self.cycle_s.observe(cycle_s)
            self.cycles.append(
                {
                    "recipe": result.recipe,
                    "cycle_s": round(cycle_s, 2),
                    "captures": result.captures,
                    "grip_mm": result.grip_mm,
                    "at": time.time(),
                }
            )

    @property
    def last_cycle(self) -> dict[str, Any] | None:
        return self.cycles[-1] if self.cycles else None

    def _safety_mode(self) -> float:
        """NaN while the link is down: a status request must not wait for (or start) a reconnection."""
        if not self.controller.robot.connected:
            return float("nan")
        try:
            return float(self.controller.robot.safety().safety_mode)
        except Exception:  # the arm not reachable: the gauge says so rather than failing the scrape
            return float("nan")

    def _free_bytes(self) -> float:
        where = self.journal.path.parent if self.journal is not None else self.controller.config.path.parent
        return float(shutil.disk_usage(where).free)

    def health(self) -> tuple[bool, list[str]]:
        problems = []
        if not self.unit.running:
            problems.append("the state machine's thread is not running")
        if not self.controller.plc.connected:
            problems.append("the PLC link is down")
        return not problems, problems

    def document(self) -> dict[str, Any]:
        ok, problems = self.health()
        free_mb = self._free_bytes() / 1e6
        return {
            "ok": ok,
            "problems": problems,
            "state": State(self.unit.current).name,
            "mode": self.unit.mode.name,
            "alarm": self.unit.alarm,
            "alarm_name": alarm_name(self.unit.alarm) if self.unit.alarm else None,
            "alarm_text": self.unit.alarm_text,
            "alarm_action": ALARM_ACTIONS.get(self.unit.alarm, ""),
            "counters": dict(self.counts),
            "last_cycle": self.last_cycle,
            "robot_safety_mode": (mode := _known(self._safety_mode())),
            "robot_safety": None if mode is None else _safety_name(mode),
            "plc_heartbeat_age_s": round(self.controller.plc.heartbeat_age_s(), 2),
            "journal": str(self.journal.path) if self.journal else None,
            "journal_bytes": self.journal.size_bytes() if self.journal else 0,
            "failed_captures_bytes": self.images.size_bytes() if self.images else 0,
            "disk_free_mb": round(free_mb, 1),
            "disk_low": free_mb < self.min_free_mb,
            "journal_on_reserve": self.journal.on_reserve if self.journal else False,
            "journal_unwritten": self.journal.unwritten if self.journal else 0,
            "uptime_s": round(time.time() - self.started, 1),
            "states_entered": len(history := self.unit.history),  # since the daemon started
            "recent_states": [state.name for state in history[-RECENT_STATES:]],  # a state shorter than a poll too
        }

    def metrics(self) -> bytes:
        return generate_latest(self.registry)

    def pallet(self) -> dict[str, Any]:
        """The open pallet's map, as the controller knows it now (its number the PLC's until a Reset names it:
        a restart resumes the pallet in place)."""
        c = self.controller
        seq = c.zones.pallet_seq if c.zones.pallet_seq is not None else c.plc.plc.pallet_seq if c.plc.plc else None
        return pallet_map(c.pallet_results, c.pallet_found, c.config.file.pallet.inner_mm, seq)

    def image(self, path: str) -> tuple[bytes, str] | None:
        """`/captures/ID.jpg` (a kept capture, drawn in) or `/images/PATH` (a saved failed capture): its
        bytes and content type; None for no such image."""
        if path.startswith("/captures/") and path.endswith(".jpg") and self.last_captures is not None:
            number = path.removeprefix("/captures/").removesuffix(".jpg")
            jpeg = self.last_captures.jpeg(int(number)) if number.isdigit() else None
            return (jpeg, JPEG) if jpeg is not None else None
        if path.startswith("/images/") and self.images is not None:
            file = self.images.file(unquote(path.removeprefix("/images/")))
            return (file.read_bytes(), PNG) if file is not None else None
        return None


def _safety_name(mode: float) -> str:
    """The UR's name for a safety mode, for a person: "normal", "protective stop", ..."""
    try:
        return SafetyMode(int(mode)).name.lower().replace("_", " ")
    except ValueError:
        return f"safety mode {mode:g}"


def _known(value: float) -> float | None:
    """A gauge's value for JSON: NaN (not known, as Prometheus reads it) is null there."""
    return None if math.isnan(value) else value


class StatusServer:
    """The HTTP endpoints on their own threads: a slow client never holds the cell up."""

    def __init__(self, status: CellStatus, host: str, port: int) -> None:
        self.status = status
        handler = _handler(status)
        self.server = ThreadingHTTPServer((host, port), handler)
        self.server.daemon_threads = True
        self._thread = threading.Thread(target=self.server.serve_forever, name="cell-http", daemon=True)

    @property
    def address(self) -> str:
        host, port = self.server.server_address[:2]
        return f"{host!s}:{port}"

    def start(self) -> None:
        self._thread.start()
        log.info("status_serving", address=self.address)

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self._thread.join(timeout=5)


def _handler(status: CellStatus) -> type[BaseHTTPRequestHandler]:
    json_views: dict[str, Callable[[], dict[str, Any]]] = {
        "/status": status.document,
        "/pallet": status.pallet,
        "/captures": lambda: status.last_captures.listing() if status.last_captures else {"taken": 0, "captures": []},
        "/cycles": lambda: {"kept": CYCLES_KEPT, "cycles": list(status.cycles)},
    }

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 (the standard library's name)
            path = self.path.split("?", 1)[0]
            if path == "/health":
                ok, problems = status.health()
                self._send(
                    200 if ok else 503, "application/json", json.dumps({"ok": ok, "problems": problems}).encode()
                )
            elif path in json_views:
                self._send(200, "application/json", json.dumps(json_views[path]()).encode())
            elif path == "/metrics":
                self._send(200, CONTENT_TYPE_LATEST, status.metrics())
            elif path in ("/", "/index.html"):
                self._send(200, "text/html; charset=utf-8", page_html())
            elif (image := status.image(path)) is not None:
                self._send(200, image[1], image[0])
            else:
                self._send(
                    404,
                    "application/json",
                    json.dumps(
                        {"error": f"no {path}; try /, /health, /status, /metrics, /pallet, /captures or /cycles"}
                    ).encode(),
                )

        def _refuse(self) -> None:
            """Any method but GET: the cell takes its commands from the line's PLC, never over HTTP."""
            body = json.dumps(
                {"error": f"{self.command} refused: read-only; commands belong to the line's PLC"}
            ).encode()
            self._send(405, "application/json", body, {"Allow": "GET", "Connection": "close"})

        do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse  # noqa: N815 (the standard library's names)

        def _send(self, code: int, kind: str, body: bytes, headers: dict[str, str] | None = None) -> None:
            self.send_response(code)
            for name, value in (headers or {}).items():
                self.send_header(name, value)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            if kind.startswith(("application/json", "text/html")):
                self.send_header("Cache-Control", "no-store")  # the page polls: always what the cell knows now
            self.end_headers()
            try:
                self.wfile.write(body)
            except (BrokenPipeError, ConnectionResetError):  # the client gave up waiting: nothing to tell it
                pass

        def log_message(self, format: str, *args: Any) -> None:  # the access log would drown the cell's own
            pass

    return Handler
