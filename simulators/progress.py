"""One progress line for the long commands (`demo`, `bench cell`, `bench faults`, `bench accuracy`,
`bench assignment`), their log in a file.

On a terminal, pages of JSON log lines hide what a person wants to know: what is being done and how
far it is. There the log goes to a file and stderr shows one line, rewritten in place and cleared at
the end, when the file's path is printed. Elsewhere (CI, pipes, tests) the log stays on stderr as
every command's does, and goes to the file too where one is named.

The work is one per process, as the terminal has one line: a command opens it with `shown`, and the
loops over its units of work report with `doing`, `detail`, `advance` and `each`, which do nothing
while none is open (a test or `bench all` calling the same functions).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO, TypeVar

import structlog

from cell.logs import log_to_file

T = TypeVar("T")
log = structlog.get_logger("simulators.progress")
REDRAW_S = 1.0  # the elapsed time goes on between units of work
DEFAULT_WIDTH = 80  # a terminal that does not tell its width
CLEAR = "\r\x1b[K"  # back to the line's start, erase to its end


def add_log_option(parser: argparse.ArgumentParser, default: str) -> None:
    """`--log FILE`, the same for every command that shows a progress line."""
    parser.add_argument(
        "--log",
        type=Path,
        help=f"a file for the JSON log lines (default on a terminal, which shows a progress line instead: "
        f"{default}; elsewhere none: the log stays on stderr, copied to the file where one is named)",
    )


class _Work:
    """How far the work is, and the line that shows it on a terminal (`terminal` None: shown nowhere)."""

    def __init__(self, what: str, total: int, unit: str, estimate: bool, terminal: TextIO | None) -> None:
        self.what, self.total, self.unit, self.estimate = what, total, unit, estimate
        self.terminal = terminal
        self.done = 0
        self.what_now = ""  # what is being done
        self.how_far = ""  # how far the unit under way is, in words
        self.fraction = 0.0  # of it done
        self.started = time.monotonic()
        self.lock = threading.Lock()
        self.stopped = threading.Event()

    def elapsed_s(self) -> float:
        return time.monotonic() - self.started

    def text(self) -> str:
        """How far, then the time (before what is under way: a narrow terminal cuts the line's end)."""
        elapsed_s = self.elapsed_s()
        parts = [f"{self.what}: {self.done}/{self.total} {self.unit}, {_duration(elapsed_s)} elapsed"]
        progressed = self.done + self.fraction
        if self.estimate and 0 < progressed < self.total:
            parts[0] += f", about {_duration(elapsed_s / progressed * (self.total - progressed))} left"
        if self.what_now or self.how_far:
            parts.append(": ".join(p for p in (self.what_now, self.how_far) if p))
        return " | ".join(parts)

    def draw(self) -> None:
        if self.terminal is None:
            return
        with self.lock:
            try:
                width = os.get_terminal_size(self.terminal.fileno()).columns or DEFAULT_WIDTH  # 0: not told
            except OSError:
                width = DEFAULT_WIDTH
            self.terminal.write(CLEAR + self.text()[: max(width - 1, 10)])  # a character short: never a wrap
            self.terminal.flush()

    def redraw_until_stopped(self) -> None:
        while not self.stopped.wait(REDRAW_S):
            self.draw()

    def clear(self) -> None:
        if self.terminal is None:
            return
        with self.lock:
            self.terminal.write(CLEAR)
            self.terminal.flush()


_work: _Work | None = None


def on_terminal() -> bool:
    """Whether a progress line shows: what a command prints on the way may be left to it."""
    return sys.stderr.isatty()


@contextmanager
def shown(
    what: str, total: int, unit: str, log_file: Path | None, default_log: Path, estimate: bool = True
) -> Iterator[None]:
    """The work of `total` units while the block runs, its line on stderr where that is a terminal;
    the log in `log_file` (on a terminal, if None, in `default_log`). `estimate`: the units take
    about alike, so the time left may be told from those done."""
    global _work
    terminal = on_terminal()
    path = log_file or (default_log if terminal else None)
    file = None
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        file = path.open("w")
    log_to_file(file, on_stderr=not terminal)
    work = _Work(what, total, unit, estimate, sys.stderr if terminal else None)
    redraw = threading.Thread(target=work.redraw_until_stopped, name="progress", daemon=True)
    if terminal:
        work.draw()
        redraw.start()
    _work = work
    log.info("work_started", what=what, units=total, unit=unit)
    try:
        yield
    finally:
        log.info("work_ended", what=what, done=work.done, elapsed_s=round(work.elapsed_s(), 1))
        _work = None
        if terminal:
            work.stopped.set()
            redraw.join()
            work.clear()
        log_to_file(None)
        if file is not None and path is not None:
            file.close()
            if terminal:
                print(f"log: {path.resolve()}", file=sys.stderr)
            else:
                log.info("log_written", file=str(path.resolve()))


def doing(what: str) -> None:
    """What is being done now (a seed, a fault, a row of a table)."""
    if _work is not None:
        _work.what_now, _work.how_far, _work.fraction = what, "", 0.0
        _work.draw()


def detail(text: str, fraction: float = 0.0) -> None:
    """How far the unit under way is: in words, and as the share of it done (0 to 1)."""
    if _work is not None and (text, fraction) != (_work.how_far, _work.fraction):
        _work.how_far, _work.fraction = text, min(max(fraction, 0.0), 1.0)
        _work.draw()


def advance() -> None:
    """One unit done."""
    if _work is not None:
        _work.done, _work.fraction = _work.done + 1, 0.0
        _work.draw()


def each(items: Iterable[T]) -> Iterator[T]:
    """The items, one unit done after each (whatever the loop's body does with it, `continue` too)."""
    for item in items:
        yield item
        advance()


def _duration(seconds: float) -> str:
    minutes, s = divmod(int(seconds), 60)
    hours, m = divmod(minutes, 60)
    return f"{hours}h{m:02d}m" if hours else f"{m}m{s:02d}s" if m else f"{s}s"
