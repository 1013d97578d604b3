"""The PackML tags over OPC UA (cell/opcua.py): cell.yaml's keys checked, the node tree browsed by names,
the states passing by a subscription, a client's write refused, and the security a non-loopback endpoint
must have: only Basic256Sha256 endpoints, only the configured user. The server is served from a stand-in
of the cell, to a real asyncua client over loopback; its certificates are made by docs/daemon.md's command."""

from __future__ import annotations

import asyncio
import socket
import time
from collections import deque
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import pytest
from asyncua import Client, ua
from asyncua.ua.uaerrors import BadUserAccessDenied

from cell.alarms import CellError
from cell.config import OpcUa, load_cell
from cell.opcua import NAMESPACE_URI, VARIABLES, CellTags, PackMLServer, PackMLTags
from cell.results import DELIVERED, PickResult, skipped
from cell.status import CellStatus
from drivers.plc_interface import Mode, State
from simulators.harness.run import TWIN_CONFIG
from tests.opcua_checks import OFF_LOOPBACK, USER, StandIn, make_keys, probe_secured, serving
from tests.opcua_watch import PACKML_TREE, STATE_PATH, Changes, browse, subscribe_to_the_state, tree
from tests.sims import run_privately, twin_config
from vision.errors import ConfigError

TIMEOUT_S = 60.0  # for a data change to arrive: generous, CI may be slow


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return make_keys(tmp_path_factory.mktemp("opcua-keys"))


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def open_settings() -> OpcUa:
    return OpcUa(enabled=True, endpoint=f"opc.tcp://127.0.0.1:{free_port()}", update_s=0.05)


def secured_settings(keys: dict[str, Path], certificate: str = "server") -> OpcUa:
    return OpcUa(
        enabled=True,
        endpoint=f"opc.tcp://127.0.0.1:{free_port()}",
        update_s=0.05,
        certificate_file=str(keys[f"{certificate}_cert"]),
        private_key_file=str(keys[f"{certificate}_key"]),
        user=USER,
        password_file=str(keys["password"]),
    )


# ---------------------------------------------------------------------------------------------- cell.yaml


def test_it_is_off_by_default_on_loopback_and_on_in_the_twins_example() -> None:
    default = OpcUa()
    assert (default.enabled, default.endpoint, default.secured) == (False, "opc.tcp://127.0.0.1:4840", False)
    twin = load_cell(TWIN_CONFIG).file.daemon.opcua
    assert twin.enabled and twin.host == "127.0.0.1" and not twin.secured


@pytest.mark.parametrize(
    ("opcua", "key", "words"),
    [
        ({"enabled": True, "endpoint": "http://127.0.0.1:4840"}, "daemon.opcua.endpoint", "should match pattern"),
        ({"enabled": True, "endpoint": "opc.tcp://127.0.0.1:70000"}, "daemon.opcua.endpoint", "beyond 65535"),
        ({"enabled": True, "endpoint": "opc.tcp://127.0.0.1"}, "daemon.opcua.endpoint", "should match pattern"),
        ({"enabled": True, "update_s": 0}, "daemon.opcua.update_s", "greater than 0"),
        ({"enabled": True, "passwrd_file": "x"}, "daemon.opcua.passwrd_file", "unknown key"),
        (
            {"enabled": True, "endpoint": "opc.tcp://0.0.0.0:4840"},
            "daemon.opcua.certificate_file",
            "opc.tcp://0.0.0.0:4840 is not on loopback, so it must be secured",
        ),
        (
            {"enabled": True, "endpoint": "opc.tcp://cell-7.plant:4840"},
            "daemon.opcua.certificate_file",
            "is not on loopback",
        ),
        ({"enabled": True, "user": "line"}, "daemon.opcua.user", "given without daemon.opcua.certificate_file"),
    ],
)
def test_a_bad_opcua_key_names_the_file_and_the_key(tmp_path, opcua, key, words) -> None:
    path = twin_config(tmp_path, daemon__opcua=opcua)
    with pytest.raises(ConfigError) as raised:
        load_cell(path)
    assert (raised.value.path, raised.value.key) == (str(path), key)
    assert words in raised.value.expected


def test_an_endpoint_off_loopback_needs_every_key_of_its_security_and_its_files(tmp_path, keys) -> None:
    secured = {
        "enabled": True,
        "endpoint": "opc.tcp://10.20.0.5:4840",
        "certificate_file": str(keys["server_cert"]),
        "private_key_file": str(keys["server_key"]),
        "user": USER,
        "password_file": str(keys["password"]),
    }
    assert load_cell(twin_config(tmp_path, daemon__opcua=secured)).file.daemon.opcua.secured
    for key in ("private_key_file", "user", "password_file"):
        path = twin_config(
            tmp_path, f"without-{key}.yaml", daemon__opcua={k: v for k, v in secured.items() if k != key}
        )
        with pytest.raises(ConfigError, match="is not on loopback, so it must be secured") as raised:
            load_cell(path)
        assert raised.value.key == f"daemon.opcua.{key}"
    path = twin_config(tmp_path, "no-password.yaml", daemon__opcua={**secured, "password_file": "nowhere/password"})
    with pytest.raises(ConfigError, match="does not exist") as raised:
        load_cell(path)
    assert raised.value.key == "daemon.opcua.password_file"
    path = twin_config(tmp_path, "disabled.yaml", daemon__opcua={"endpoint": "opc.tcp://10.20.0.5:4840"})
    assert not load_cell(path).file.daemon.opcua.enabled  # off: nothing is served, nothing to secure


# ---------------------------------------------------------------------------------------------- the cell's tags


def delivered(cycle_s: float, ended_ago_s: float) -> PickResult:
    now = time.monotonic()
    return PickResult("s2-small", DELIVERED, 3, started_s=now - ended_ago_s - cycle_s, ended_s=now - ended_ago_s)


def test_the_tags_are_read_off_the_cells_status_every_state_entered_once() -> None:
    unit = SimpleNamespace(
        history=[State.STOPPED, State.RESETTING, State.IDLE, State.STARTING, State.EXECUTE, State.HOLDING, State.HELD],
        current=State.HELD,
        mode=Mode.PRODUCTION,
        alarm=42,
        alarm_text="the camera sent no frame in 10 s",
    )
    zones = SimpleNamespace(conveyor_ready=lambda: False, pallet_present=lambda: True)
    results = deque([delivered(10.0, 400.0), delivered(12.0, 200.0), delivered(14.0, 100.0), delivered(20.0, 10.0)])
    results.append(PickResult("s2-small", skipped("pin not found"), 2, ended_s=time.monotonic()))
    controller = SimpleNamespace(results=results, zones=zones, left_on_pallets=2)
    status = SimpleNamespace(unit=unit, controller=controller, counts={"delivered": 4, "skipped": 1, "failed": 0})
    read = CellTags(cast(CellStatus, status))
    first = read()
    assert first.states == tuple(unit.history)
    assert first.stop_reason == first.alarm == (42, "the camera sent no frame in 10 s")
    assert first.mach_speed == pytest.approx(60.0 / 13.0)  # the median own cycle of the delivered
    assert first.cur_mach_speed == pytest.approx(3 * 60.0 / 300.0)  # three delivered in the last five minutes
    assert (first.blocked, first.starved, first.processed, first.defective) == (True, False, 4, 2)
    assert read().states == (State.HELD,)  # nothing entered since: the state as it is
    unit.history += [State.UNHOLDING, State.EXECUTE, State.COMPLETING, State.COMPLETE]
    unit.current, unit.alarm, unit.alarm_text = State.COMPLETE, 0, ""
    complete = read()
    assert complete.states == (State.UNHOLDING, State.EXECUTE, State.COMPLETING, State.COMPLETE)
    assert complete.stop_reason == (42, "the camera sent no frame in 10 s") and complete.alarm == (0, "")
    assert complete.starved  # Complete: nothing left on the pallet it can take
    unit.history += [State.RESETTING, State.IDLE]
    unit.current = State.IDLE
    assert read().stop_reason == (0, "")  # a Reset clears it


# ---------------------------------------------------------------------------------------------- open, on loopback


def test_a_client_browses_the_packml_tree_by_names_and_reads_the_cells_tags(tmp_path) -> None:
    cell, settings = StandIn(), open_settings()

    async def read() -> dict[str, Any]:
        async with Client(settings.endpoint, timeout=30) as client:
            values = {
                path: await (await browse(client, "WicketCell", *path.split("/"))).read_value() for path in VARIABLES
            }
            state = await browse(client, *STATE_PATH)
            return {
                "values": values,
                "tree": await tree(await browse(client, "WicketCell")),
                "namespace": (await client.get_namespace_array())[(await state.read_browse_name()).NamespaceIndex],
                "access": await state.read_attribute(ua.AttributeIds.AccessLevel),
                "endpoints": [(e.SecurityPolicyUri, e.SecurityMode) for e in await client.get_endpoints()],
            }

    with serving(settings, tmp_path / "cell.yaml", cell):
        seen = asyncio.run(read())
    assert seen["tree"] == PACKML_TREE
    assert seen["namespace"] == NAMESPACE_URI
    values = seen["values"]
    assert (
        values["Status/StateCurrent"] == int(State.STOPPED)
        and values["BaseStateMachine/CurrentState"].Text == "Stopped"
    )
    assert (values["Status/UnitModeCurrent"], values["Status/MachSpeed"], values["Status/CurMachSpeed"]) == (
        1,
        4.0,
        2.5,
    )
    assert (values["Status/EquipmentBlocked"], values["Status/EquipmentStarved"]) == (False, True)
    assert (values["Admin/ProdProcessedCount"], values["Admin/ProdDefectiveCount"]) == (7, 1)
    assert (values["Admin/Alarm/ID"], values["Admin/Alarm/Message"]) == (80, "1 wicket(s) left on the pallet")
    assert values["Admin/StopReason/ID"] == 61
    assert seen["access"].Value.Value == ua.AccessLevel.CurrentRead.mask
    assert seen["endpoints"] == [("http://opcfoundation.org/UA/SecurityPolicy#None", ua.MessageSecurityMode.None_)]


def test_a_subscriber_sees_every_state_the_cell_enters_in_order(tmp_path) -> None:
    cell, settings = StandIn(), open_settings()
    passing = [State.RESETTING, State.IDLE, State.STARTING, State.EXECUTE, State.COMPLETING, State.COMPLETE]

    async def watch() -> Changes:
        async with Client(settings.endpoint, timeout=30) as client:
            subscription, changes = await subscribe_to_the_state(client)
            await _until(lambda: len(changes.seen) >= 2)  # the values as they are now
            cell.enter(*passing)  # all within one update: each must still pass by
            await _until(lambda: len(changes.seen) >= 2 + 2 * len(passing))
            await subscription.delete()
        return changes

    with serving(settings, tmp_path / "cell.yaml", cell):
        changes = asyncio.run(watch())
    numbers, names = changes.of("StateCurrent"), changes.of("CurrentState")
    assert numbers == [int(State.STOPPED)] + [int(s) for s in passing]
    assert names == ["Stopped", "Resetting", "Idle", "Starting", "Execute", "Completing", "Complete"]


def test_a_clients_write_is_refused(tmp_path) -> None:
    cell, settings = StandIn(), open_settings()

    async def write() -> tuple[type[BaseException] | None, int]:
        async with Client(settings.endpoint, timeout=30) as client:
            state = await browse(client, *STATE_PATH)
            refused: type[BaseException] | None = None
            try:
                await state.write_value(ua.Variant(int(State.EXECUTE), ua.VariantType.Int32))
            except BadUserAccessDenied as error:
                refused = type(error)
            return refused, await state.read_value()

    with serving(settings, tmp_path / "cell.yaml", cell):
        refused, after = asyncio.run(write())
    assert refused is BadUserAccessDenied and after == int(State.STOPPED)


def test_a_reading_that_fails_leaves_the_server_serving_and_the_next_one_shown(tmp_path) -> None:
    cell, settings, failures = StandIn(), open_settings(), [RuntimeError("the status half-built")] * 3

    def flaky() -> PackMLTags:
        if failures:
            raise failures.pop()
        return cell()

    async def shown() -> int:
        async with Client(settings.endpoint, timeout=30) as client:
            state = await browse(client, *STATE_PATH)
            async with asyncio.timeout(TIMEOUT_S):
                while await state.read_value() != int(State.STOPPED):  # UNDEFINED (0) until a reading worked
                    await asyncio.sleep(0.05)
            return len(failures)

    with serving(settings, tmp_path / "cell.yaml", flaky):
        assert asyncio.run(shown()) == 0


def test_an_endpoint_in_use_is_a_clear_error_at_start(tmp_path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        settings = OpcUa(enabled=True, endpoint=f"opc.tcp://127.0.0.1:{port}")
        with pytest.raises(CellError, match=f"cannot serve OPC UA on opc.tcp://127.0.0.1:{port}"):
            PackMLServer(settings, tmp_path / "cell.yaml", StandIn()).start()


def test_the_daemon_refuses_to_start_while_its_endpoint_is_taken(tmp_path) -> None:
    """Before it connects a device or serves its status: a clear line, and exit 2 (systemd tries again)."""
    seen = run_privately("tests.opcua_checks", "check", "daemon_on_a_taken_endpoint", str(tmp_path), timeout_s=300)
    assert seen["returncode"] == 2, seen["stderr"]
    assert f"wicket-cell run: cannot serve OPC UA on {seen['endpoint']}: " in seen["stderr"]
    assert "address already in use" in seen["stderr"]


# ---------------------------------------------------------------------------------------------- secured


def test_a_secured_server_offers_only_basic256sha256_and_lets_in_only_its_user(tmp_path, keys) -> None:
    settings = secured_settings(keys)
    with serving(settings, tmp_path / "cell.yaml", StandIn()):
        probed = asyncio.run(probe_secured(settings.endpoint, keys))
    assert_secured(probed)


def test_off_loopback_in_a_private_namespace_the_same_security_is_served(keys) -> None:
    """On an address of a network interface (not loopback), as cell.yaml must then have it."""
    probed = run_privately("tests.opcua_checks", "check", "off_loopback", str(keys["password"].parent), timeout_s=300)
    assert probed["endpoint"] == f"opc.tcp://{OFF_LOOPBACK}:4840"
    assert "is not on loopback, so it must be secured" in probed["unsecured_refused"]
    assert_secured(probed)


def assert_secured(probed: dict[str, Any]) -> None:
    assert probed["endpoints"] == [
        ["Basic256Sha256", "Sign", ["UserName"]],
        ["Basic256Sha256", "SignAndEncrypt", ["UserName"]],
    ]
    outcomes = probed["outcomes"]
    assert outcomes["anonymous, no security"].startswith("no channel")
    assert outcomes["anonymous, secured"] == "BadIdentityTokenRejected"
    assert outcomes["wrong password"] == outcomes["other user"] == "BadUserAccessDenied"
    assert outcomes["the user"] == f"read {int(State.STOPPED)}"


def test_a_certificate_without_the_application_uri_or_with_another_key_is_named(tmp_path, keys) -> None:
    without_uri = secured_settings(keys, certificate="no_uri")
    with pytest.raises(ConfigError, match="subjectAltName has no URI:urn:wicket-cell") as raised:
        PackMLServer(without_uri, tmp_path / "cell.yaml", StandIn()).start()
    assert raised.value.key == "daemon.opcua.certificate_file"
    other_key = secured_settings(keys).model_copy(update={"private_key_file": str(keys["client_key"])})
    with pytest.raises(ConfigError, match="is not the key of daemon.opcua.certificate_file") as raised:
        PackMLServer(other_key, tmp_path / "cell.yaml", StandIn()).start()
    assert raised.value.key == "daemon.opcua.private_key_file"


async def _until(condition: Any) -> None:
    """Wait for a data change the server must send, within a generous bound."""
    async with asyncio.timeout(TIMEOUT_S):
        while not condition():
            await asyncio.sleep(0.02)
