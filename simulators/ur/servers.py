"""The sockets of the simulated UR controller: RTDE (30004), dashboard (29999), script (30003), control.

The first three speak what the real controller speaks, so the unmodified ur-rtde client drives
them. The control socket (JSON lines) is the simulator's own: it reads the state and the move log,
sets the arm's digital inputs and injects faults.
"""

from __future__ import annotations

import re
import socket
import socketserver
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

from drivers.ur_interface import RuntimeState, SafetyMode
from simulators.control import answer_json_lines
from simulators.ur.controller import Controller, Timing
from simulators.ur.rtde_types import flatten, group, packer, type_of

RTDE_PORT, DASHBOARD_PORT, SCRIPT_PORT, CONTROL_PORT = 30004, 29999, 30003, 30100
PROTOCOL_VERSION = 2
CONTROLLER_VERSION = (5, 11, 1, 108318)
POLYSCOPE_VERSION = "URSoftware 5.11.1.108318 (Mar 22 2023)"
SERIAL_NUMBER = "20235500042"
_HEADER = struct.Struct(">HB")


class _Server(socketserver.ThreadingTCPServer):
    allow_reuse_address = True
    daemon_threads = True

    def __init__(self, address: tuple[str, int], handler: type, controller: Controller, faults: Faults) -> None:
        self.controller = controller
        self.faults = faults
        self.connections: set[socket.socket] = set()
        self.connections_lock = threading.Lock()
        self.control: Any = None  # the control socket's server only: what it answers (Control)
        super().__init__(address, handler)

    def drop_connections(self) -> int:
        with self.connections_lock:
            dropped = list(self.connections)
        for sock in dropped:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        return len(dropped)


class Faults:
    """Faults injected through the control socket, read by the servers."""

    def __init__(self) -> None:
        self.stall_until = 0.0  # wall clock: no RTDE data packets before this
        self.dashboard_delay_s = 0.0
        self.refuse_rtde_until = 0.0

    def stalled(self) -> bool:
        return time.monotonic() < self.stall_until


class _Tracked(socketserver.BaseRequestHandler):
    server: _Server

    def setup(self) -> None:
        self.request.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self.server.connections_lock:
            self.server.connections.add(self.request)
        self._note("opened")

    def finish(self) -> None:
        with self.server.connections_lock:
            self.server.connections.discard(self.request)
        self._note("closed")

    def _note(self, what: str) -> None:
        with self.server.controller.lock:
            self.server.controller.log(
                f"{type(self).__name__.removesuffix('Handler').lower()} connection {self.client_address[1]} {what}"
            )


def _receive_exactly(sock: socket.socket, count: int) -> bytes:
    data = b""
    while len(data) < count:
        chunk = sock.recv(count - len(data))
        if not chunk:
            raise ConnectionError("peer closed")
        data += chunk
    return data


def _names(payload: bytes) -> list[str]:
    """Variable names of a recipe request; ur-rtde ends its list with a comma."""
    return [name for name in payload.decode().strip("\x00").split(",") if name]


class RtdeHandler(_Tracked):
    """One RTDE client: its recipes, and a thread streaming its output recipes once started."""

    def handle(self) -> None:
        if time.monotonic() < self.server.faults.refuse_rtde_until:
            return
        self.send_lock = threading.Lock()
        self.outputs: list[tuple[int, list[str], list[str], struct.Struct, float]] = []
        self.inputs: dict[int, tuple[list[str], list[str], struct.Struct]] = {}
        self.streaming = threading.Event()
        self.closed = threading.Event()
        streamer = threading.Thread(target=self._stream, daemon=True)
        streamer.start()
        try:
            while True:
                size, kind = _HEADER.unpack(_receive_exactly(self.request, 3))
                self._on_packet(chr(kind), _receive_exactly(self.request, size - 3))
        except (ConnectionError, OSError, struct.error):
            pass
        finally:
            self.closed.set()
            self.streaming.set()
            streamer.join(timeout=1)

    def _send(self, kind: str, payload: bytes) -> None:
        with self.send_lock:
            self.request.sendall(_HEADER.pack(len(payload) + 3, ord(kind)) + payload)

    def _on_packet(self, kind: str, payload: bytes) -> None:
        controller = self.server.controller
        if kind == "V":
            self._send("V", bytes([int(struct.unpack(">H", payload)[0] == PROTOCOL_VERSION)]))
        elif kind == "v":
            self._send("v", struct.pack(">IIII", *CONTROLLER_VERSION))
        elif kind == "O":
            (frequency,) = struct.unpack(">d", payload[:8])
            names = _names(payload[8:])
            types = [type_of(n) for n in names]
            recipe = len(self.outputs) + 1
            if "NOT_FOUND" not in types:
                self.outputs.append((recipe, names, types, packer(types), 1.0 / max(min(frequency, 500.0), 1.0)))
            self._send("O", bytes([recipe]) + ",".join(types).encode())
        elif kind == "I":
            names = _names(payload)
            types = [type_of(n) for n in names]
            recipe = len(self.inputs) + 1
            if "NOT_FOUND" not in types:
                self.inputs[recipe] = (names, types, packer(types))
            self._send("I", bytes([recipe]) + ",".join(types).encode())
        elif kind == "S":
            self._send("S", b"\x01")
            self.streaming.set()
        elif kind == "P":
            self.streaming.clear()
            self._send("P", b"\x01")
        elif kind == "U":
            received = time.monotonic()
            inputs = self.inputs.get(payload[0])
            if inputs is not None:
                names, types, layout = inputs
                values = group(types, layout.unpack(payload[1 : 1 + layout.size]))
                with controller.lock:
                    controller.apply_inputs(names, values, received)

    def _stream(self) -> None:
        try:
            self._stream_packets()
        except Exception as error:  # a streaming bug must show, not freeze the client's view silently
            with self.server.controller.lock:
                self.server.controller.log(f"rtde stream ended: {error!r}")
            raise

    def _stream_packets(self) -> None:
        controller = self.server.controller
        due: dict[int, float] = {}
        sent: dict[int, float] = {}  # when each recipe's last packet went, while streaming without a stall
        while not self.closed.is_set():
            if not self.streaming.is_set():
                sent.clear()
                self.streaming.wait()
            if self.closed.is_set():
                return
            now = time.monotonic()
            if self.server.faults.stalled():
                sent.clear()
                time.sleep(0.002)
                continue
            packets = []
            with controller.lock:
                for recipe, names, types, layout, period in self.outputs:
                    if now >= due.get(recipe, 0.0):
                        due[recipe] = max(due.get(recipe, now) + period, now)
                        if recipe in sent:
                            controller.timing.packet(now - sent[recipe], period)
                        sent[recipe] = now
                        values = [controller.value(n) for n in names]
                        packets.append(bytes([recipe]) + layout.pack(*flatten(types, values)))
            try:
                for packet in packets:
                    self._send("U", packet)
            except OSError:
                return
            wake = min(due.values(), default=now + 0.002)
            time.sleep(max(wake - time.monotonic(), 0.0005))


def dashboard_reply(controller: Controller, line: str) -> str:
    """The controller's answer to one dashboard command, worded as PolyScope 5 words it."""
    command = line.strip()
    lower = command.lower()
    c = controller
    if lower == "polyscopeversion":
        return POLYSCOPE_VERSION
    if lower == "get serial number":
        return SERIAL_NUMBER
    if lower == "get robot model":
        return c.model.name[:-1].upper()
    if lower == "is in remote control":
        return "true"
    if lower == "robotmode":
        return f"Robotmode: {c.robot_mode.name}"
    if lower == "safetystatus":
        return f"Safetystatus: {c.safety_mode.name}"
    if lower == "safetymode":
        return f"Safetymode: {c.safety_mode.name}"
    if lower == "programstate":
        name = f"{c.program}.urp" if c.program else (c.loaded_program or "<unnamed>")
        return f"{c.runtime_state.name} {name}"
    if lower == "running":
        return f"Program running: {str(c.runtime_state == RuntimeState.PLAYING).lower()}"
    if lower == "get loaded program":
        return f"Loaded program: {c.loaded_program}" if c.loaded_program else "No program loaded"
    if lower == "power on":
        return "Powering on" if c.power_on() else "Failed to execute: power on"
    if lower == "power off":
        c.power_off()
        return "Powering off"
    if lower == "brake release":
        return "Brake releasing" if c.brake_release() else "Failed to execute: brake release"
    if lower == "unlock protective stop":
        return c.unlock_protective_stop()
    if lower == "close safety popup":
        return "closing safety popup"
    if lower == "close popup":
        return "closing popup"
    if lower == "restart safety":
        c.restart_safety()
        return "Restarting safety"
    if lower == "stop":
        c.stop_program("dashboard stop")
        return "Stopped"
    if lower == "play":
        return "Starting program" if c.play() else "Failed to execute: play"
    if lower == "pause":
        return "Pausing program" if c.pause() else "Failed to execute: pause"
    if lower.startswith("load "):
        path = command[5:].strip()
        if not path.endswith(".urp"):
            return f"File not found: {path}"
        c.loaded_program = path
        return f"Loading program: {path}"
    return f"could not understand: '{command}'"


class DashboardHandler(_Tracked):
    def handle(self) -> None:
        stream = self.request.makefile("rwb", buffering=0)
        try:
            stream.write(b"Connected: Universal Robots Dashboard Server\n")
            for raw in stream:
                line = raw.decode(errors="replace").strip()
                if self.server.faults.dashboard_delay_s:
                    time.sleep(self.server.faults.dashboard_delay_s)
                if line.lower() in ("quit", "shutdown"):
                    stream.write(b"Disconnected\n" if line.lower() == "quit" else b"Shutting down\n")
                    return
                with self.server.controller.lock:
                    reply = dashboard_reply(self.server.controller, line)
                stream.write(reply.encode() + b"\n")
        except OSError:
            pass


_PROGRAM = re.compile(r"^def\s+\w+\s*\(\s*\)\s*:.*?^end\b", re.S | re.M)


class ScriptHandler(_Tracked):
    """The script socket: a complete `def ...(): ... end` program starts the emulated control script."""

    def handle(self) -> None:
        text = ""
        try:
            while True:
                chunk = self.request.recv(65536)
                if not chunk:
                    return
                text += chunk.decode(errors="replace")
                match = _PROGRAM.search(text)
                while match:
                    with self.server.controller.lock:
                        self.server.controller.load_script(match.group(0))
                    text = text[match.end() :]
                    match = _PROGRAM.search(text)
                text = text[-200_000:]
        except OSError:
            pass


class ControlHandler(_Tracked):
    """The simulator's own control socket (simulators/control.py): state, move log, inputs, faults."""

    def handle(self) -> None:
        answer_json_lines(self.request.makefile("rwb", buffering=0), self.server.control)


FAULTS = (
    "drop_rtde",
    "stall_stream",
    "protective_stop",
    "emergency_stop",
    "violation",
    "fault",
    "refuse_script",
    "dashboard_delay",
    "lose_kicks",
)


class Simulator:
    """The four servers around one controller."""

    def __init__(self, host: str, controller: Controller, control_port: int = CONTROL_PORT) -> None:
        self.controller = controller
        self.faults = Faults()
        self.servers: list[_Server] = []
        for port, handler in (
            (RTDE_PORT, RtdeHandler),
            (DASHBOARD_PORT, DashboardHandler),
            (SCRIPT_PORT, ScriptHandler),
            (control_port, ControlHandler),
        ):
            self.servers.append(_Server((host, port), handler, controller, self.faults))
        self.rtde = self.servers[0]
        self.answers = ControllerControl(controller, self.faults, self.rtde)
        for server in self.servers:
            server.control = self.answers.handle
        self._threads = [
            threading.Thread(target=s.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True) for s in self.servers
        ]

    def start(self) -> None:
        self.controller.start()
        for thread in self._threads:
            thread.start()

    def close(self) -> None:
        for server in self.servers:
            server.shutdown()
            server.drop_connections()
            server.server_close()
        self.controller.close()


class ControllerControl:
    """The UR simulator's control requests over its controller: state, IO, the move log, timing, the
    finger stand-in and the faults. Served on a socket by Simulator, or called in the same process
    (`rtde`: the RTDE server whose connections the drop_rtde fault cuts, where there is one)."""

    def __init__(self, controller: Controller, faults: Faults, rtde: _Server | None = None) -> None:
        self.controller = controller
        self.faults = faults
        self.rtde = rtde

    def handle(self, request: dict) -> dict:
        c = self.controller
        command = request["cmd"]
        handlers: dict[str, Callable[[], dict]] = {
            "state": lambda: c.snapshot(),
            "io": c.io,
            "path": lambda: c.path_since(int(request.get("since", 0)), int(request.get("limit", 1000))),
            "timing": lambda: self._timing(request),
            "moves": lambda: {"moves": c.move_log()},
            "set_inputs": lambda: self._set_inputs(request),
            "fingers": lambda: self._fingers(request),
            "release_emergency_stop": lambda: self._locked(c.release_emergency_stop),
            "fault": lambda: self._fault(request),
        }
        if command not in handlers:
            raise KeyError(f"unknown cmd {command!r}; expected one of {sorted(handlers)}")
        with c.lock:
            return handlers[command]()

    def _timing(self, request: dict) -> dict:
        """How well real time was kept; with `"restart": true`, a new measurement starts after this answer."""
        report = self.controller.timing.report()
        if request.get("restart"):
            self.controller.timing = Timing()
        return report

    @staticmethod
    def _locked(action: Callable[[], None]) -> dict:
        action()
        return {}

    def _set_inputs(self, request: dict) -> dict:
        bits = 0
        mask = 0
        for shift, key in ((0, "standard"), (16, "tool")):
            for index, value in (request.get(key) or {}).items():
                mask |= 1 << (shift + int(index))
                bits |= int(bool(value)) << (shift + int(index))
        self.controller.set_digital_inputs(bits, mask)
        return {"digital_inputs": self.controller.digital_inputs}

    def _fingers(self, request: dict) -> dict:
        fingers = self.controller.fingers
        fingers.enabled = bool(request.get("enabled", True))
        fingers.pins = tuple(bool(p) for p in request.get("pins", fingers.pins))  # type: ignore[assignment]
        fingers.fingers.delay_s = float(request.get("delay_s", fingers.fingers.delay_s))
        return {"fingers": {"enabled": fingers.enabled, "pins": list(fingers.pins), "delay_s": fingers.fingers.delay_s}}

    def _fault(self, request: dict) -> dict:
        name = request["name"]
        c, f = self.controller, self.faults
        seconds = float(request.get("seconds", 0.0))
        if name == "drop_rtde":
            if self.rtde is None:
                raise KeyError("drop_rtde: no RTDE connections to drop (the controller runs in the same process)")
            f.refuse_rtde_until = time.monotonic() + seconds
            return {"dropped": self.rtde.drop_connections()}
        if name == "stall_stream":
            f.stall_until = time.monotonic() + seconds
            if request.get("inputs_too"):  # the link stalls both ways: the watchdog's kicks are lost with the stream
                c.lose_kicks_until(f.stall_until)
        elif name == "protective_stop":
            if "at_fraction" in request:
                c.protective_stop_at_fraction = float(request["at_fraction"])
            else:
                c.protective_stop(str(request.get("reason", "injected fault")))
        elif name == "emergency_stop":
            c.emergency_stop()
        elif name in ("violation", "fault"):
            c.safety_fault(SafetyMode.VIOLATION if name == "violation" else SafetyMode.FAULT)
        elif name == "refuse_script":
            c.refuse_scripts = int(request.get("count", 1))
        elif name == "dashboard_delay":
            f.dashboard_delay_s = seconds
        elif name == "lose_kicks":  # the RTDE watchdog's kicks do not arrive: it expires and stops the program
            c.lose_kicks_until(time.monotonic() + seconds)
        else:
            raise KeyError(f"unknown fault {name!r}; expected one of {list(FAULTS)}")
        return {}
