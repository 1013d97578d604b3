"""The operator's page watched in a browser: Debian's chromium, driven by playwright's Python package
(no browser downloaded), loads the daemon's page and records what its DOM showed as the cell worked.

`PageWatch` is a thread that owns its own playwright instance (playwright's sync API is bound to the
thread that started it): tests/daemon_checks.py starts it beside the daemon on the twin and puts its
record in the JSON it prints; tests/test_operator_page.py uses `launch` against a server of its own.
"""

from __future__ import annotations

import threading
import time
import traceback
from pathlib import Path
from typing import Any

from playwright.sync_api import Browser, ConsoleMessage, Page, Playwright, sync_playwright

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--disable-dev-shm-usage",
]
VIEWPORT = {"width": 1400, "height": 1100}
POLL_S = 0.25  # the page itself polls once a second: four looks a second see each of its updates
NOT_ANSWERING = "daemon not answering"
REQUEST_FAILED = "Failed to load resource"  # how chromium logs a request that got no answer
# What the page shows, read off its DOM (the ids of cell/page/index.html).
SHOWN_JS = """() => ({
  state: document.getElementById("state").textContent,
  alarm_code: document.getElementById("alarm-code").textContent,
  alarm_text: document.getElementById("alarm-text").textContent,
  alarm_action: document.getElementById("alarm-action").textContent,
  connection: document.getElementById("connection").textContent,
  pallet: document.getElementById("map").dataset.pallet || null,
  wickets: Number(document.getElementById("map").dataset.wickets),
  captures: document.querySelectorAll("#captures img").length,
  cycle_points: Number(document.getElementById("cycles").dataset.points || 0),
  states_entered: Number(document.getElementById("history").dataset.entered),
  recent_states: JSON.parse(document.getElementById("history").dataset.recent),
})"""


def missing() -> str | None:
    """Why no browser test can run here, or None."""
    return None if CHROMIUM.exists() else f"no {CHROMIUM} (Debian's chromium package; `make test` installs it)"


def launch(playwright: Playwright) -> Browser:
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)


def shown(page: Page) -> dict[str, Any]:
    return dict(page.evaluate(SHOWN_JS))


def watch_errors(page: Page, errors: list[str]) -> None:
    """Collect what breaks the page: an exception its script throws, an error it logs. A request that
    finds no daemon is the browser's log, not the page's error: the page is made to carry on then."""

    def logged(message: ConsoleMessage) -> None:
        if message.type == "error" and not message.text.startswith(REQUEST_FAILED):
            errors.append(f"console: {message.text}")

    page.on("pageerror", lambda error: errors.append(f"pageerror: {error}"))
    page.on("console", logged)


class PageWatch(threading.Thread):
    """Loads `url` and looks at the page every POLL_S until `stop`: every state the page listed as
    entered, in order (NOT_ANSWERING among them while it said the daemon did not answer), the alarm texts,
    the map's wicket count per pallet, the script's errors; a screenshot when it first shows an alarm
    and one at the end, in `screenshots` (a folder)."""

    def __init__(self, url: str, screenshots: Path) -> None:
        super().__init__(name="page-watch", daemon=True)
        self.url = url
        self.screenshots = screenshots
        self._stopping = threading.Event()
        self._entered = 0  # how many states the daemon had entered at the last look
        self.record: dict[str, Any] = {
            "states": [],
            "alarm_texts": [],
            "alarm_actions": [],
            "map_wickets": {},  # pallet seq -> the most wickets its map showed
            "errors": [],
            "looks": 0,
            "last": None,
            "screenshots": {},
            "failure": None,
        }

    def start(self) -> None:
        why = missing()
        if why is not None:
            self.record["missing"] = why
            return
        super().start()

    def wait_shown(self, state: str, timeout_s: float = 30.0) -> bool:
        """Wait (bounded) until the page has shown `state`: a state the run leaves at once is seen by the
        page's once-a-second look only if the run waits for it. At once when no browser watches."""
        deadline = time.monotonic() + timeout_s
        while self.is_alive() and state not in self.record["states"]:
            if time.monotonic() > deadline:
                return False
            time.sleep(POLL_S)
        return state in self.record["states"]

    def stop(self, timeout_s: float = 60.0) -> dict[str, Any]:
        """Stop looking (a screenshot first) and the browser; what the page showed."""
        self._stopping.set()
        if self.is_alive():
            self.join(timeout_s)
        return self.record

    def run(self) -> None:
        try:
            with sync_playwright() as playwright:
                browser = launch(playwright)
                try:
                    self._watch(browser.new_page(viewport=VIEWPORT))  # type: ignore[arg-type]  # a TypedDict
                finally:
                    browser.close()
        except Exception:  # the record says how the watch failed: the test reads it
            self.record["failure"] = traceback.format_exc()

    def _watch(self, page: Page) -> None:
        watch_errors(page, self.record["errors"])
        page.goto(self.url)
        self.screenshots.mkdir(parents=True, exist_ok=True)
        while not self._stopping.wait(POLL_S):
            self._look(page)
        self._look(page)
        self._screenshot(page, "end")

    def _look(self, page: Page) -> None:
        now = shown(page)
        record = self.record
        record["looks"] += 1
        record["last"] = now
        if NOT_ANSWERING in now["connection"]:
            self._entered = 0  # the daemon that answers next counts its states from its own start
            if record["states"][-1:] != [NOT_ANSWERING]:
                record["states"].append(NOT_ANSWERING)
        else:
            record["states"].extend(self._entered_since_last_look(now["states_entered"], now["recent_states"]))
        if now["alarm_text"] and now["alarm_text"] not in record["alarm_texts"]:
            record["alarm_texts"].append(now["alarm_text"])
            record["alarm_actions"].append(now["alarm_action"])
            if "alarm" not in record["screenshots"]:
                self._screenshot(page, "alarm")
        if now["pallet"] is not None:
            seen = record["map_wickets"]
            seen[now["pallet"]] = max(seen.get(now["pallet"], 0), now["wickets"])

    def _entered_since_last_look(self, entered: int, recent: list[str]) -> list[str]:
        """The states the page's list of the latest ones gained since the last look (all of them, should the
        count have begun again unseen)."""
        new = entered if entered < self._entered else entered - self._entered
        self._entered = entered
        return recent[len(recent) - min(new, len(recent)) :]

    def _screenshot(self, page: Page, name: str) -> None:
        path = self.screenshots / f"operator-page-{name}.png"
        page.screenshot(path=str(path), full_page=True)
        self.record["screenshots"][name] = str(path)


def wait_for(page: Page, check: Any, timeout_s: float = 60.0) -> dict[str, Any]:
    """What the page shows once `check(shown)` holds (bounded: AssertionError with the last look)."""
    deadline = time.monotonic() + timeout_s
    while True:
        now = shown(page)
        if check(now):
            return now
        if time.monotonic() > deadline:
            raise AssertionError(f"the page never showed what was waited for; it showed {now}")
        time.sleep(POLL_S)
