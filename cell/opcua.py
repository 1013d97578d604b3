"""PackML over OPC UA: the cell's state, mode, speeds, counts and alarm as an object shaped like OPC 30050's
PackMLBaseObjectType (`Objects/WicketCell`), for a line's SCADA or MES.

`wicket-cell run` serves it when cell.yaml says `daemon.opcua.enabled: true` (docs/daemon.md, "PackML over
OPC UA"). The asyncua server runs its own asyncio loop on a thread of its own and reads the cell every
`update_s`: it only reads what the cell shows and never calls into the state machine, so neither a client
nor a failing server can hold the cell up. No value is writable by a client. On a loopback endpoint the
server is open (SecurityPolicy None, anonymous); secured, it offers only Basic256Sha256 (Sign,
SignAndEncrypt) and lets in only cell.yaml's user.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import statistics
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC
from pathlib import Path
from typing import Any

import structlog
from asyncua import Node, Server, ua
from asyncua.crypto.permission_rules import User, UserRole
from asyncua.server.user_managers import UserManager
from cryptography import x509

from cell.alarms import NO_ALARM, CellError
from cell.config import OpcUa
from cell.results import OutcomeKind
from cell.status import CellStatus
from drivers.plc_interface import Mode, State
from vision.errors import ConfigError

log = structlog.get_logger("cell.opcua")
NAMESPACE_URI = "urn:wicket-cell:packml"
OBJECT_NAME = "WicketCell"
START_TIMEOUT_S = 60.0  # the address space is built in seconds, minutes on a loaded machine
CLOSE_TIMEOUT_S = 10.0
SPEED_WINDOW_S = 300.0  # CurMachSpeed: the deliveries of the last five minutes
SPEED_CYCLES = 20  # MachSpeed: the median own cycle of the last twenty delivered wickets
# A fault that takes the cell out of its work: its alarm is the StopReason until the next Reset.
STOPPED_BY_FAULT = {State.HOLDING, State.HELD, State.SUSPENDING, State.SUSPENDED, State.ABORTING, State.ABORTED}
V = ua.VariantType
# Every variable under Objects/WicketCell: its path of browse names and its type.
VARIABLES: dict[str, ua.VariantType] = {
    "BaseStateMachine/CurrentState": V.LocalizedText,
    "Status/StateCurrent": V.Int32,
    "Status/UnitModeCurrent": V.Int32,
    "Status/MachSpeed": V.Float,
    "Status/CurMachSpeed": V.Float,
    "Status/EquipmentBlocked": V.Boolean,
    "Status/EquipmentStarved": V.Boolean,
    "Admin/ProdProcessedCount": V.Int32,
    "Admin/ProdDefectiveCount": V.Int32,
    "Admin/Alarm/ID": V.Int32,
    "Admin/Alarm/Message": V.String,
    "Admin/StopReason/ID": V.Int32,
    "Admin/StopReason/Message": V.String,
}


@dataclass(frozen=True)
class PackMLTags:
    """One reading of the cell, as the tags show it."""

    states: tuple[State, ...]  # every state entered since the last reading, oldest first; the current one last
    mode: Mode
    mach_speed: float  # wickets per minute
    cur_mach_speed: float  # wickets per minute
    blocked: bool
    starved: bool
    processed: int
    defective: int
    alarm: tuple[int, str]  # code, message
    stop_reason: tuple[int, str]

    def values(self) -> dict[str, object]:
        """The variables' values but the state's (which pass by one after the other: `states`)."""
        return {
            "Status/UnitModeCurrent": int(self.mode),
            "Status/MachSpeed": self.mach_speed,
            "Status/CurMachSpeed": self.cur_mach_speed,
            "Status/EquipmentBlocked": self.blocked,
            "Status/EquipmentStarved": self.starved,
            "Admin/ProdProcessedCount": self.processed,
            "Admin/ProdDefectiveCount": self.defective,
            "Admin/Alarm/ID": self.alarm[0],
            "Admin/Alarm/Message": self.alarm[1],
            "Admin/StopReason/ID": self.stop_reason[0],
            "Admin/StopReason/Message": self.stop_reason[1],
        }


def state_name(state: State) -> str:
    """PackML's name of a state, as CurrentState shows it: "Execute", "Idle", "Complete"."""
    return state.name.capitalize()


class CellTags:
    """Reads the running cell's tags off its status for the server (on the server's thread, reads only)."""

    def __init__(self, status: CellStatus) -> None:
        self.status = status
        self._seen = 0  # the unit's states entered that a reading gave already
        self._stop_reason = (NO_ALARM, "")

    def __call__(self) -> PackMLTags:
        unit, controller = self.status.unit, self.status.controller
        entered = unit.history[self._seen :]
        self._seen += len(entered)
        for state in entered:
            if state == State.RESETTING:
                self._stop_reason = (NO_ALARM, "")
            elif state in STOPPED_BY_FAULT and unit.alarm != NO_ALARM:
                self._stop_reason = (unit.alarm, unit.alarm_text)
        results = controller.results.copy()  # one C call: the event thread appends meanwhile
        delivered = [r for r in results if r.outcome is not None and r.outcome.kind == OutcomeKind.DELIVERED]
        cycles_s = [r.ended_s - r.started_s for r in delivered[-SPEED_CYCLES:]]
        recent = sum(r.ended_s >= time.monotonic() - SPEED_WINDOW_S for r in delivered)
        return PackMLTags(
            states=tuple(entered) or (unit.current,),
            mode=unit.mode,
            mach_speed=60.0 / statistics.median(cycles_s) if cycles_s else 0.0,
            cur_mach_speed=recent * 60.0 / SPEED_WINDOW_S,
            blocked=not controller.zones.conveyor_ready(),
            starved=not controller.zones.pallet_present() or unit.current == State.COMPLETE,
            processed=self.status.counts["delivered"],
            defective=controller.left_on_pallets,
            alarm=(unit.alarm, unit.alarm_text),
            stop_reason=self._stop_reason,
        )


class _OneUser(UserManager):
    """The one user cell.yaml names, with the password of its file; anyone else is refused."""

    def __init__(self, name: str, password: str) -> None:
        self.name, self.password = name.encode(), password.encode()

    def get_user(
        self, iserver: Any, username: str | None = None, password: str | None = None, certificate: Any = None
    ) -> User | None:
        if username is None or password is None:
            return None
        name_ok = hmac.compare_digest(username.encode(), self.name)
        password_ok = hmac.compare_digest(password.encode(), self.password)  # both compared: no early answer
        return User(role=UserRole.User, name=username) if name_ok and password_ok else None


class PackMLServer:
    """The OPC UA server on its own thread and asyncio loop, showing what `read` gives every `update_s`."""

    def __init__(self, settings: OpcUa, source: Path, read: Callable[[], PackMLTags]) -> None:
        """`source`: the cell.yaml, which the settings' files are relative to and errors name."""
        self.settings = settings
        self.source = source
        self.read = read
        self._started = threading.Event()
        self._failure: Exception | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._closing: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._run, name="cell-opcua", daemon=True)
        logging.getLogger("asyncua").setLevel(logging.WARNING)  # it tells every session and request at INFO

    def start(self) -> None:
        """Serve, or raise why not (the address in use, a certificate that is not one) before the cell moves."""
        self._thread.start()
        if not self._started.wait(START_TIMEOUT_S):
            raise CellError(f"the OPC UA server did not start on {self.settings.endpoint} in {START_TIMEOUT_S:g} s")
        if self._failure is not None:
            raise self._failure
        log.info("opcua_serving", endpoint=self.settings.endpoint, secured=self.settings.secured)

    def close(self) -> None:
        loop, closing = self._loop, self._closing
        if loop is not None and closing is not None and self._thread.is_alive():
            try:
                loop.call_soon_threadsafe(closing.set)
            except RuntimeError:  # its loop ended meanwhile (the server failed): nothing left to close
                pass
        self._thread.join(timeout=CLOSE_TIMEOUT_S)

    def _run(self) -> None:
        try:
            asyncio.run(self._serve())
        except Exception as error:  # the server died: the cell goes on without it, and says so
            log.exception("opcua_failed", error=str(error))
            if not self._started.is_set():  # it never served: the daemon must not start as if it did
                self._failure = CellError(f"the OPC UA server could not start on {self.settings.endpoint}: {error}")
        finally:
            self._started.set()  # a start that failed before it could say so is not left waiting

    async def _serve(self) -> None:
        try:
            server = await self._server()
            nodes = await _packml_object(server)
            await server.start()
        except (ConfigError, CellError) as error:
            self._failure = error
            return
        except OSError as error:
            self._failure = CellError(f"cannot serve OPC UA on {self.settings.endpoint}: {error}")
            return
        self._loop, self._closing = asyncio.get_running_loop(), asyncio.Event()
        self._started.set()
        shown: dict[str, object] = {}
        try:
            while not self._closing.is_set():
                await self._update(server, nodes, shown)
                try:
                    await asyncio.wait_for(self._closing.wait(), self.settings.update_s)
                except TimeoutError:
                    pass
            await self._update(server, nodes, shown)  # the cell as it ended (Stopped), for a last read
        finally:
            await server.stop()

    async def _update(self, server: Server, nodes: dict[str, Node], shown: dict[str, object]) -> None:
        try:
            await _show(server, nodes, shown, self.read())
        except Exception as error:  # a reading that failed is tried again at the next update
            log.exception("opcua_update_failed", error=str(error))

    async def _server(self) -> Server:
        settings = self.settings
        server = Server(user_manager=self._user() if settings.secured else None)
        await server.init()
        server.set_endpoint(settings.endpoint)
        server.set_server_name("wicket-cell")
        await server.set_application_uri(settings.application_uri)
        server.allow_remote_admin(False)
        if settings.secured:
            await self._load_certificate(server)
            server.set_security_policy(
                [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt, ua.SecurityPolicyType.Basic256Sha256_Sign]
            )
            server.set_identity_tokens([ua.UserNameIdentityToken])
        else:
            server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
            server.set_identity_tokens([ua.AnonymousIdentityToken])
        return server

    def _file(self, key: str) -> Path:
        relative = getattr(self.settings, key)
        assert relative is not None, "load_cell checks that a secured endpoint has all its files"
        return (self.source.parent / relative).resolve()

    def _refused(self, key: str, expected: str) -> ConfigError:
        return ConfigError(str(self.source), f"daemon.opcua.{key}", f"{self._file(key)}: {expected}")

    def _user(self) -> _OneUser:
        try:
            password = self._file("password_file").read_text(encoding="utf-8").removesuffix("\n")
        except (OSError, UnicodeDecodeError) as error:
            raise self._refused("password_file", f"cannot be read ({error})") from None
        if not password:
            raise self._refused("password_file", "is empty; expected the user's password")
        assert self.settings.user is not None, "load_cell checks that a secured endpoint has its user"
        return _OneUser(self.settings.user, password)

    async def _load_certificate(self, server: Server) -> None:
        try:
            await server.load_certificate(str(self._file("certificate_file")))
        except Exception as error:  # asyncua raises what its decoder raises
            raise self._refused("certificate_file", f"expected an X.509 certificate, PEM or DER ({error})") from None
        try:
            await server.load_private_key(str(self._file("private_key_file")))
        except Exception as error:
            raise self._refused("private_key_file", f"expected an RSA private key, PEM ({error})") from None
        certificate, key = server.iserver.certificate, server.iserver.private_key
        assert certificate is not None and key is not None
        if certificate.public_key().public_numbers() != key.public_key().public_numbers():
            raise self._refused("private_key_file", "is not the key of daemon.opcua.certificate_file")
        if self.settings.application_uri not in _uris(certificate):
            raise self._refused(
                "certificate_file",
                f"its subjectAltName has no URI:{self.settings.application_uri} (daemon.opcua.application_uri): "
                "clients refuse a server whose certificate does not name its application URI",
            )


def _uris(certificate: x509.Certificate) -> list[str]:
    try:
        names = certificate.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return []
    return names.get_values_for_type(x509.UniformResourceIdentifier)


async def _packml_object(server: Server) -> dict[str, Node]:
    """Objects/WicketCell in its own namespace, its objects and read-only variables, by their paths."""
    index = await server.register_namespace(NAMESPACE_URI)
    objects: dict[str, Node] = {"": await server.nodes.objects.add_object(_node_id(index, ""), _name(index, ""))}
    variables: dict[str, Node] = {}
    for path, kind in VARIABLES.items():
        folder, _, name = path.rpartition("/")
        parts = folder.split("/")
        for depth in range(len(parts)):
            inner = "/".join(parts[: depth + 1])
            if inner not in objects:
                parent = objects["/".join(parts[:depth])]
                objects[inner] = await parent.add_object(_node_id(index, inner), _name(index, parts[depth]))
        variables[path] = await objects[folder].add_variable(
            _node_id(index, path), _name(index, name), ua.Variant(_initial(kind), kind)
        )
    return variables


def _node_id(index: int, path: str) -> ua.NodeId:
    """A stable string id: "WicketCell.Status.StateCurrent"."""
    return ua.NodeId(ua.String(".".join([OBJECT_NAME, *path.split("/")]) if path else OBJECT_NAME), ua.Int16(index))


def _name(index: int, name: str) -> ua.QualifiedName:
    return ua.QualifiedName(name or OBJECT_NAME, index)


def _initial(kind: ua.VariantType) -> object:
    return {V.LocalizedText: ua.LocalizedText(""), V.String: "", V.Boolean: False, V.Float: 0.0}.get(kind, 0)


async def _show(server: Server, nodes: dict[str, Node], shown: dict[str, object], tags: PackMLTags) -> None:
    """Write what changed: the counts, speeds and alarm first (a client told of the state reads them as they
    were then), then each state entered, one after the other (a subscriber sees every one)."""
    changes = list(tags.values().items())
    for state in tags.states:
        changes += [("Status/StateCurrent", int(state)), ("BaseStateMachine/CurrentState", state_name(state))]
    for path, value in changes:
        if shown.get(path) == value:
            continue
        kind = VARIABLES[path]
        variant = ua.Variant(ua.LocalizedText(str(value)) if kind == V.LocalizedText else value, kind)
        now = ua.DateTime.now(UTC)
        await server.write_attribute_value(
            nodes[path].nodeid, ua.DataValue(variant, SourceTimestamp=now, ServerTimestamp=now)
        )
        shown[path] = value
