"""An OPC UA client of the cell's PackML tags, as a line's SCADA would be one: it finds StateCurrent from
the Objects folder by browse names, subscribes to the state's changes and records every one.

`OpcUaWatch` runs on a thread of its own with its own asyncio loop, beside a check that drives the cell
(tests/daemon_checks.py); tests/test_opcua.py uses the same browsing against the server alone.
"""

from __future__ import annotations

import asyncio
import threading
import time
from typing import Any

from asyncua import Client, Node, ua
from asyncua.common.subscription import Subscription

from cell.config import load_cell
from cell.opcua import NAMESPACE_URI, OBJECT_NAME, VARIABLES, state_name
from drivers.plc_interface import State
from simulators.harness.run import TWIN_CONFIG

OPCUA_ENDPOINT = load_cell(TWIN_CONFIG).file.daemon.opcua.endpoint  # where the twin's daemon serves the tags
STATE_PATH = (OBJECT_NAME, "Status", "StateCurrent")
CURRENT_STATE_PATH = (OBJECT_NAME, "BaseStateMachine", "CurrentState")
PUBLISHING_MS = 50.0
CAUGHT_UP_S = 30.0  # for the state /status names to come in: the server shows it within an update
PACKML_TREE: dict[
    str, Any
] = {  # the browse names under Objects/WicketCell and the variables' types, as cell/opcua.py makes them
    "BaseStateMachine": {"CurrentState": "LocalizedText"},
    "Status": {
        "StateCurrent": "Int32",
        "UnitModeCurrent": "Int32",
        "MachSpeed": "Float",
        "CurMachSpeed": "Float",
        "EquipmentBlocked": "Boolean",
        "EquipmentStarved": "Boolean",
    },
    "Admin": {
        "ProdProcessedCount": "Int32",
        "ProdDefectiveCount": "Int32",
        "Alarm": {"ID": "Int32", "Message": "String"},
        "StopReason": {"ID": "Int32", "Message": "String"},
    },
}


async def browse(client: Client, *names: str) -> Node:
    """The node at this path of browse names (in the cell's namespace) from the Objects folder."""
    index = await client.get_namespace_index(NAMESPACE_URI)
    node = client.nodes.objects
    for name in names:
        for child in await node.get_children():
            if await child.read_browse_name() == ua.QualifiedName(name, index):
                node = child
                break
        else:
            raise LookupError(f"no {name!r} under {await node.read_browse_name()}")
    return node


async def tree(node: Node) -> dict[str, Any]:
    """Browse names below `node`: an object's children as a dict, a variable as its value's type name."""
    found: dict[str, Any] = {}
    for child in await node.get_children():
        name = (await child.read_browse_name()).Name
        if await child.read_node_class() == ua.NodeClass.Variable:
            found[name] = (await child.read_data_type_as_variant_type()).name
        else:
            found[name] = await tree(child)
    return found


class Changes:
    """A subscription's handler: each data change of StateCurrent and CurrentState, in the order the server
    sent them."""

    def __init__(self, nodes: dict[ua.NodeId, str]) -> None:
        self.nodes = nodes
        self.seen: list[tuple[str, Any]] = []

    def datachange_notification(self, node: Node, value: Any, data: Any) -> None:
        self.seen.append((self.nodes[node.nodeid], _plain(value)))

    def of(self, name: str) -> list[Any]:
        return [value for variable, value in self.seen if variable == name]


async def subscribe_to_the_state(client: Client) -> tuple[Subscription, Changes]:
    """StateCurrent and CurrentState, found by browse names, subscribed with a queue (no change is lost)."""
    state, current = await browse(client, *STATE_PATH), await browse(client, *CURRENT_STATE_PATH)
    changes = Changes({state.nodeid: "StateCurrent", current.nodeid: "CurrentState"})
    subscription = await client.create_subscription(PUBLISHING_MS, changes)
    await subscription.subscribe_data_change([state, current], queuesize=100)
    return subscription, changes


class OpcUaWatch:
    """Connects, browses, subscribes to StateCurrent and CurrentState; `stop` gives what it saw, and every
    variable's value then."""

    def __init__(self, url: str) -> None:
        self.url = url
        self._subscribed = threading.Event()
        self._stopping = threading.Event()
        self._failure: BaseException | None = None
        self._result: dict[str, Any] = {}
        self._until = ""  # the CurrentState to wait for before the record ends
        self._thread = threading.Thread(target=self._run, name="opcua-watch", daemon=True)

    def start(self, timeout_s: float = 120.0) -> None:
        self._thread.start()
        if not self._subscribed.wait(timeout_s):
            raise TimeoutError(f"no OPC UA subscription to {self.url} in {timeout_s:g} s")
        if self._failure is not None:
            raise RuntimeError(f"the OPC UA watch of {self.url} failed: {self._failure!r}")

    def stop(self, state: str, timeout_s: float = 60.0) -> dict[str, Any]:
        """Once `state` (its name in /status: "COMPLETE"), where the cell is now, has come in by the
        subscription (the server shows it within an update): the record."""
        self._until = state_name(State[state])
        self._stopping.set()
        self._thread.join(timeout_s)
        if self._failure is not None:
            return {"error": repr(self._failure), **self._result}
        return self._result

    def _run(self) -> None:
        try:
            asyncio.run(self._watch())
        except BaseException as error:  # told to the check by start or stop
            self._failure = error
        finally:
            self._subscribed.set()

    async def _watch(self) -> None:
        async with Client(self.url, timeout=30) as client:
            subscription, changes = await subscribe_to_the_state(client)
            self._subscribed.set()
            while not self._stopping.is_set():
                await asyncio.sleep(0.1)
            deadline = time.monotonic() + CAUGHT_UP_S
            while changes.of("CurrentState")[-1:] != [self._until] and time.monotonic() < deadline:
                await asyncio.sleep(0.1)
            shown = await (await browse(client, *STATE_PATH)).read_value()
            await subscription.delete()
            values = {
                path: _plain(await (await browse(client, OBJECT_NAME, *path.split("/"))).read_value())
                for path in VARIABLES
            }
            self._result = {
                "state_current": changes.of("StateCurrent"),
                "current_state": changes.of("CurrentState"),
                "shown_at_stop": shown,
                "values": values,  # every variable's, by its path ("Admin/ProdProcessedCount")
                "tree": await tree(await browse(client, OBJECT_NAME)),
            }


def _plain(value: Any) -> Any:
    """A value as JSON carries it: a LocalizedText's text."""
    return value.Text if isinstance(value, ua.LocalizedText) else value
