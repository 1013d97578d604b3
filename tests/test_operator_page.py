"""The operator's page and its endpoints, served by the daemon's StatusServer over a stand-in for the
controller (what the HTTP threads read of it): the JSON's shape, the images, a page that names no
address outside its host, methods other than GET refused, and the page's script in chromium, through
a daemon that stops answering and comes back."""

from __future__ import annotations

import json
import re
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import cv2
import numpy as np
import pytest

from cell.captures import Shot
from cell.controller import CellController
from cell.images import ImageFolder
from cell.operator_page import JPEG_WIDTH_PX, RecentCaptures
from cell.overview import Found
from cell.results import DELIVERED, PickResult, skipped
from cell.status import CellStatus, StatusServer
from drivers.camera import Camera
from drivers.plc_interface import Mode, State
from tests import page_watch
from vision.config import SHIPPED_RECIPES, load_recipes

INNER_MM = (1130.0, 730.0)
ALARM_TEXT = "waited 5 s for the conveyor to be ready"
LEFT_REASON = "a pin was not found in the overview: hidden"


class Unit:
    current, mode, alarm, alarm_text, running = State.SUSPENDED, Mode.PRODUCTION, 61, ALARM_TEXT, True
    history = [State.RESETTING, State.IDLE, State.STARTING, State.EXECUTE, State.SUSPENDING, State.SUSPENDED]


class Plc:
    connected = True

    def heartbeat_age_s(self) -> float:
        return 0.3


class Robot:
    connected = False  # the arm not reachable: the page says so, and the status asks it nothing


class CountingCamera:
    def statistics(self) -> dict[str, int]:
        return {"frames": 12, "timeouts": 1}


def controller(tmp_path: Path, image: str) -> CellController:
    recipe = load_recipes(SHIPPED_RECIPES).recipes[0]
    to_pick = Found(recipe, np.array([900.0, 500.0, 90.0]), (np.zeros(3), np.zeros(3)), "overview-2", np.eye(4))
    results = [
        PickResult(recipe.name, DELIVERED, 3, marker_mm=[200.0, 150.0, 90.0]),
        PickResult(recipe.name, skipped(LEFT_REASON), 1, marker_mm=[560.0, 365.0, 90.0], image=image),
    ]
    stand_in = SimpleNamespace(
        unit=Unit(),
        plc=Plc(),
        robot=Robot(),
        config=SimpleNamespace(file=SimpleNamespace(pallet=SimpleNamespace(inner_mm=INNER_MM)), path=tmp_path / "x"),
        zones=SimpleNamespace(pallet_seq=4),
        pallet_results=results,
        pallet_found=[to_pick, Found(recipe, np.array([205.0, 150.0, 90.0]), to_pick.pin_tops_mm, "o", np.eye(4))],
        on_result=None,
    )
    return cast(CellController, stand_in)


def picture() -> np.ndarray:
    image = np.full((1200, 1600, 3), 90, np.uint8)
    cv2.circle(image, (800, 600), 100, (0, 255, 0), 8)
    return image


@pytest.fixture()
def served(tmp_path: Path) -> Iterator[tuple[str, CellStatus, StatusServer]]:
    images = ImageFolder(tmp_path / "failed-captures")
    saved = images.save("wicket-pinA-1", picture())
    captures = RecentCaptures(cast(Camera, CountingCamera()), kept=2)
    for name in ("overview-1", "overview-2", "wicket-pinA-1"):
        captures.keep(Shot(name, np.eye(4), f"{name}: 1 wicket", name.startswith("wicket"), picture))
    status = CellStatus(controller(tmp_path, saved), None, images, 500.0, captures)
    status.observe(PickResult("s2-small", DELIVERED, 3, started_s=10.0, ended_s=17.5))
    server = StatusServer(status, "127.0.0.1", 0)
    server.start()
    try:
        yield f"http://{server.address}", status, server
    finally:
        server.close()


def get(url: str) -> tuple[int, str, bytes]:
    with urllib.request.urlopen(url, timeout=10) as answer:
        return answer.status, answer.headers["Content-Type"], answer.read()


def get_json(url: str) -> Any:
    code, kind, body = get(url)
    assert (code, kind) == (200, "application/json")
    return json.loads(body)


def test_the_page_is_served_and_names_no_address_outside_its_host(served) -> None:
    url, _, _ = served
    code, kind, body = get(url + "/")
    page = body.decode()
    assert (code, kind) == (200, "text/html; charset=utf-8") and "<script>" in page
    assert re.findall(r"https?:|//[a-z0-9.-]+\.[a-z]{2,}", page, re.I) == []  # nothing fetched from elsewhere
    assert re.findall(r"""(?:src|href)\s*=\s*["'](?!/|#|data:)""", page) == []
    assert "Commands belong to the line's PLC" in page


def test_the_status_carries_the_alarm_its_text_and_what_to_do(served) -> None:
    url, _, _ = served
    status = get_json(url + "/status")
    assert (status["state"], status["alarm"], status["alarm_name"]) == ("SUSPENDED", 61, "ConveyorNotReady")
    assert status["alarm_text"] == ALARM_TEXT and "conveyor" in status["alarm_action"]
    assert status["robot_safety_mode"] is None and status["robot_safety"] is None
    assert status["states_entered"] == 6 and status["recent_states"][-2:] == ["SUSPENDING", "SUSPENDED"]


def test_the_pallet_map_has_each_wicket_once_with_its_outcome_and_the_left_ones_marked(served) -> None:
    url, _, _ = served
    pallet = get_json(url + "/pallet")
    assert pallet["pallet_seq"] == 4 and pallet["inner_mm"] == list(INNER_MM)
    outcomes = [(w["marker_mm"][:2], w["outcome"], w["left"]) for w in pallet["wickets"]]
    # the wicket found again 5 mm from the delivered one is that one
    assert outcomes == [
        ([200.0, 150.0], "delivered", False),
        ([560.0, 365.0], "skipped", True),
        ([900.0, 500.0], "to pick", False),
    ]
    assert pallet["counts"] == {"delivered": 1, "skipped": 1, "failed": 0, "to pick": 1}
    left = pallet["wickets"][1]
    assert left["reason"] == LEFT_REASON
    code, kind, body = get(url + left["image"])
    assert (code, kind) == (200, "image/png") and cv2.imdecode(
        np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR
    ).shape == (1200, 1600, 3)


def test_the_last_captures_are_served_drawn_in_as_jpeg_the_oldest_let_go(served) -> None:
    url, _, _ = served
    listing = get_json(url + "/captures")
    assert listing["taken"] == 3 and listing["camera"] == {"frames": 12, "timeouts": 1}
    assert [(c["name"], c["failed"]) for c in listing["captures"]] == [("wicket-pinA-1", True), ("overview-2", False)]
    code, kind, body = get(url + listing["captures"][0]["url"])
    image = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
    assert (code, kind, image.shape) == (200, "image/jpeg", (600, JPEG_WIDTH_PX, 3))
    assert image[300, 400 + 50, 1] > 200  # the circle drawn in: green
    for gone in ("/captures/1.jpg", "/captures/x.jpg", "/images/../../etc/passwd", "/images/nothing.png"):
        with pytest.raises(urllib.error.HTTPError) as refused:
            get(url + gone)
        assert refused.value.code == 404, gone


def test_the_cycle_history_is_kept_for_the_plot(served) -> None:
    url, status, _ = served
    cycles = get_json(url + "/cycles")
    assert [c["cycle_s"] for c in cycles["cycles"]] == [7.5] and cycles["kept"] == status.cycles.maxlen
    assert get_json(url + "/status")["last_cycle"]["cycle_s"] == 7.5


@pytest.mark.parametrize("method", ["POST", "PUT", "DELETE", "PATCH"])
def test_only_get_is_answered(served, method: str) -> None:
    url, _, _ = served
    for path in ("/", "/status", "/pallet"):
        request = urllib.request.Request(url + path, data=b'{"command": "Start"}', method=method)
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(request, timeout=10)
        assert refused.value.code == 405 and refused.value.headers["Allow"] == "GET"
        assert "commands belong to the line's PLC" in json.loads(refused.value.read())["error"]


def test_the_page_shows_the_cell_in_chromium_and_carries_on_through_a_daemon_not_answering(served) -> None:
    why = page_watch.missing()
    if why is not None:
        pytest.skip(why)
    from playwright.sync_api import sync_playwright

    url, status, server = served
    errors: list[str] = []
    with sync_playwright() as playwright:
        browser = page_watch.launch(playwright)
        try:
            page = browser.new_page()
            page_watch.watch_errors(page, errors)
            page.goto(url + "/")
            shown = page_watch.wait_for(page, lambda s: s["state"] == "SUSPENDED" and s["wickets"] == 3)
            assert shown["alarm_text"] == ALARM_TEXT and "conveyor" in shown["alarm_action"]
            assert (shown["pallet"], shown["captures"], shown["cycle_points"]) == ("4", 2, 1)
            assert shown["states_entered"] == 6 and shown["recent_states"] == [s.name for s in Unit.history]
            assert page.locator("#map .wicket[data-outcome=skipped]").count() == 1
            assert page.locator("#left img").count() == 1
            server.close()  # the daemon stops: the page says so and goes on asking
            page_watch.wait_for(page, lambda s: page_watch.NOT_ANSWERING in s["connection"])
            status.unit.alarm, status.unit.alarm_text = 0, ""
            host, port = server.address.split(":")
            again = StatusServer(status, host, int(port))  # started again on its address
            again.start()
            try:
                shown = page_watch.wait_for(page, lambda s: s["connection"] == "live")
            finally:
                again.close()
            assert (shown["state"], shown["alarm_code"], shown["alarm_text"]) == ("SUSPENDED", "no alarm", "")
        finally:
            browser.close()
    assert errors == []
