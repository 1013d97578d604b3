"""The OPC UA checks tests/test_opcua.py runs inside a private network namespace, each printing one JSON
object: a secured PackML server on an address that is not loopback (a veth pair of its own gives it;
cell.yaml must secure the endpoint there), with the clients' tries (no security, anonymous, a wrong
password, the user); and the daemon refusing to start while its endpoint is taken. Also the helpers
test_opcua.py serves and probes the server with on loopback.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import socket
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from asyncua import Client
from asyncua.ua.uaerrors import BadIdentityTokenRejected, BadUserAccessDenied

from cell.config import OpcUa, load_cell, opc_tcp_address
from cell.opcua import PackMLServer, PackMLTags
from drivers.plc_interface import Mode, State
from simulators.harness.run import TWIN_CONFIG
from simulators.netns import private
from tests.opcua_watch import STATE_PATH, browse
from tests.sims import twin_config
from vision.errors import ConfigError

USER, PASSWORD = "line-scada", "not in cell.yaml"
CLIENT_URI = "urn:wicket-cell:test-client"
OFF_LOOPBACK = "10.200.0.1"  # on a veth interface inside the private namespace


def make_certificate(folder: Path, name: str, uri: str | None) -> tuple[Path, Path]:
    """docs/daemon.md's openssl command: a self-signed certificate with the URI SAN OPC UA asks for."""
    cert, key = folder / f"{name}-cert.pem", folder / f"{name}-key.pem"  # as KEY_FILES names them
    san = f"URI:{uri},DNS:localhost" if uri else "DNS:localhost"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-sha256", "-days", "825", "-nodes"]
        + ["-keyout", str(key), "-out", str(cert), "-subj", f"/CN={name}", "-addext", f"subjectAltName={san}"]
        + ["-addext", "keyUsage=critical,digitalSignature,nonRepudiation,keyEncipherment,dataEncipherment"]
        + ["-addext", "extendedKeyUsage=serverAuth,clientAuth"],
        check=True,
        capture_output=True,
    )
    return cert, key


class StandIn:
    """What the server reads: a cell in whatever state the test puts it."""

    def __init__(self) -> None:
        self.tags = PackMLTags(
            states=(State.STOPPED,),
            mode=Mode.PRODUCTION,
            mach_speed=4.0,
            cur_mach_speed=2.5,
            blocked=False,
            starved=True,
            processed=7,
            defective=1,
            alarm=(80, "1 wicket(s) left on the pallet"),
            stop_reason=(61, "the conveyor did not become ready"),
        )
        self._entered: list[State] = []

    def enter(self, *states: State) -> None:
        self._entered += states

    def __call__(self) -> PackMLTags:
        entered, self._entered = self._entered, []
        states = tuple(entered) or (self.tags.states[-1],)
        self.tags = dataclasses.replace(self.tags, states=states)
        return self.tags


@contextmanager
def serving(settings: OpcUa, source: Path, cell: Callable[[], PackMLTags]) -> Iterator[PackMLServer]:
    server = PackMLServer(settings, source, cell)
    server.start()
    try:
        yield server
    finally:
        server.close()


async def secured_client(url: str, keys: dict[str, Path], user: str | None, password: str | None) -> Client:
    client = Client(url, timeout=30)
    client.application_uri = CLIENT_URI
    await client.set_security_string(f"Basic256Sha256,SignAndEncrypt,{keys['client_cert']},{keys['client_key']}")
    if user is not None and password is not None:
        client.set_user(user)
        client.set_password(password)
    return client


async def probe_secured(url: str, keys: dict[str, Path]) -> dict[str, Any]:
    """The endpoints a server lists, and how each kind of client fares: refused (and how) or let read."""

    async def outcome(client: Client) -> str:
        try:
            async with client:
                return f"read {await (await browse(client, *STATE_PATH)).read_value()}"
        except (BadIdentityTokenRejected, BadUserAccessDenied) as error:
            return type(error).__name__
        except Exception as error:  # the channel itself refused: how asyncua says so varies
            return f"no channel: {type(error).__name__}"

    listed = await Client(url, timeout=30).connect_and_get_server_endpoints()
    return {
        "endpoints": sorted(
            [
                e.SecurityPolicyUri.rsplit("#", 1)[1],
                e.SecurityMode.name,
                [t.TokenType.name for t in e.UserIdentityTokens],
            ]
            for e in listed
        ),
        "outcomes": {
            "anonymous, no security": await outcome(Client(url, timeout=10)),
            "anonymous, secured": await outcome(await secured_client(url, keys, None, None)),
            "wrong password": await outcome(await secured_client(url, keys, USER, "guess")),
            "other user": await outcome(await secured_client(url, keys, "admin", PASSWORD)),
            "the user": await outcome(await secured_client(url, keys, USER, PASSWORD)),
        },
    }


KEY_FILES = {
    "server_cert": "server-cert.pem",
    "server_key": "server-key.pem",
    "client_cert": "client-cert.pem",
    "client_key": "client-key.pem",
    "no_uri_cert": "no-uri-cert.pem",
    "no_uri_key": "no-uri-key.pem",
    "password": "opcua-password",
}


def make_keys(folder: Path) -> dict[str, Path]:
    """The server's and the client's certificates and keys, one without the URI, and the password file."""
    make_certificate(folder, "server", "urn:wicket-cell")
    make_certificate(folder, "client", CLIENT_URI)
    make_certificate(folder, "no-uri", None)
    (folder / KEY_FILES["password"]).write_text(PASSWORD + "\n")
    return keys_in(folder)


def keys_in(folder: Path) -> dict[str, Path]:
    return {name: folder / file for name, file in KEY_FILES.items()}


def off_loopback(folder: Path) -> dict[str, Any]:
    """`folder`: where test_opcua.py made the keys (make_keys); the cell.yaml files are written there too."""
    for command in (
        "ip link add opcua0 type veth peer name opcua1",
        f"ip addr add {OFF_LOOPBACK}/24 dev opcua0",
        "ip link set opcua0 up",
        "ip link set opcua1 up",
    ):
        subprocess.run(command.split(), check=True)
    keys, endpoint = keys_in(folder), f"opc.tcp://{OFF_LOOPBACK}:4840"
    unsecured = twin_config(folder, "unsecured.yaml", daemon__opcua={"enabled": True, "endpoint": endpoint})
    try:
        load_cell(unsecured)
        refused = ""
    except ConfigError as error:
        refused = str(error)
    secured = {
        "enabled": True,
        "endpoint": endpoint,
        "update_s": 0.05,
        "certificate_file": str(keys["server_cert"]),
        "private_key_file": str(keys["server_key"]),
        "user": USER,
        "password_file": str(keys["password"]),
    }
    config = load_cell(twin_config(folder, "secured.yaml", daemon__opcua=secured))
    settings = config.file.daemon.opcua
    with serving(settings, config.path, StandIn()):
        probed = asyncio.run(probe_secured(settings.endpoint, keys))
    return {"endpoint": settings.endpoint, "unsecured_refused": refused, **probed}


def daemon_on_a_taken_endpoint(folder: Path) -> dict[str, Any]:
    """`wicket-cell run` with the twin's cell.yaml while another process listens on its OPC UA endpoint
    (nothing else of the twin runs: the daemon must refuse before it connects anything)."""
    settings = load_cell(TWIN_CONFIG).file.daemon.opcua
    with socket.socket() as taken:
        taken.bind((settings.host, opc_tcp_address(settings.endpoint)[1]))
        taken.listen()
        daemon = subprocess.run(
            [
                sys.executable,
                "-m",
                "cell.cli",
                "run",
                "--config",
                str(TWIN_CONFIG),
                "--state-dir",
                str(folder / "state"),
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
    return {"endpoint": settings.endpoint, "returncode": daemon.returncode, "stderr": daemon.stderr[-4000:]}


CHECKS = {"off_loopback": off_loopback, "daemon_on_a_taken_endpoint": daemon_on_a_taken_endpoint}


def main(check: str, folder: Path) -> int:
    assert private(), "run me inside unshare -n"
    print(json.dumps({"check": check, **CHECKS[check](folder)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], Path(sys.argv[2])))
