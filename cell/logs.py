"""Logging for every command: structlog events on stderr, readable on a terminal, JSON lines otherwise.

Stdout stays for what a command prints (tables, JSON), so `--json` output is never mixed with logs.
The standard library's records (pymodbus, asyncua and the other libraries log through it) come out
through the same processors and renderer as structlog's own events, so that a log is one format.
Under systemd each line on stderr starts with its sd-daemon priority (`<3>`), which the journal
takes off and keeps as the line's priority.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
from collections.abc import Callable
from json import dumps
from typing import Any, TextIO

import structlog
from structlog.typing import EventDict, WrappedLogger

# Libraries log their own workings at INFO and DEBUG (pymodbus each reconnect and frame, asyncua each
# session): in the cell's log those would bury its own events. What a library warns of is kept.
LIBRARY_LEVEL = logging.WARNING
# sd-daemon(3): the syslog priority of a line on stdout or stderr, as `<N>` before it
JOURNAL_PRIORITIES = {"debug": 7, "info": 6, "warning": 4, "warn": 4, "error": 3, "critical": 2, "fatal": 2}


class _Output:
    """Where every log line goes, for structlog's events and the standard library's records alike.

    Changed in place, never replaced: a structlog logger keeps what it was built with at its first use,
    so a command that moves its log to a file (simulators/progress.py) moves every logger's."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.on_stderr = True
        self.file: TextIO | None = None
        self.console = False  # stderr is a terminal a person reads, and JSON was not asked for
        self.journal_priority = False  # stderr is the journal's stream: each line says its priority
        self.console_renderer = structlog.dev.ConsoleRenderer()

    def render(self, logger: WrappedLogger, method_name: str, event_dict: EventDict) -> str:
        """The last processor: the console's colours only where nothing but a person's terminal reads the lines."""
        if self.console and self.on_stderr and self.file is None:
            return self.console_renderer(logger, method_name, event_dict)
        event_dict = structlog.processors.format_exc_info(logger, method_name, event_dict)
        return dumps(event_dict, default=repr)  # what JSON cannot hold (a Path, a numpy number) as repr

    def write(self, line: str, level: str) -> None:
        with self.lock:
            if self.on_stderr:  # whatever sys.stderr is now: a test's capture, the daemon's
                sys.stderr.write(priority_prefix(level) + line + "\n")
                sys.stderr.flush()
            if self.file is not None:
                self.file.write(line + "\n")
                self.file.flush()


_OUTPUT = _Output()


def _writer(level: str) -> Callable[[_LineLogger, str], None]:
    def write(self: _LineLogger, line: str) -> None:
        _OUTPUT.write(line, level)

    return write


class _LineLogger:
    """structlog's logger: structlog calls the method its event's level names with the rendered line."""

    def __init__(self, name: str) -> None:
        self.name = name  # for add_logger_name: structlog's events name their logger as the library's records do

    debug = _writer("debug")
    info = msg = _writer("info")
    warning = warn = _writer("warning")
    error = exception = _writer("error")
    critical = fatal = _writer("critical")


class _RecordHandler(logging.Handler):
    """The root logger's handler: a library's record rendered as structlog's events are, at its level."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            _OUTPUT.write(self.format(record), record.levelname.lower())
        except Exception:  # a log line must never take the cell down: the standard library's own policy
            self.handleError(record)


def configure_logging(level: int = logging.INFO, json: bool | None = None) -> None:
    """`json` None: JSON unless stderr is a terminal; the daemon always logs JSON (for the journal of systemd)."""
    shared: list[Any] = [
        structlog.processors.add_log_level,
        structlog.stdlib.add_logger_name,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
    ]
    _OUTPUT.console = sys.stderr.isatty() if json is None else not json
    _OUTPUT.journal_priority = stderr_is_journal()
    structlog.configure(
        processors=[*shared, _OUTPUT.render],
        wrapper_class=structlog.make_filtering_bound_logger(level),
        logger_factory=lambda *names: _LineLogger(str(names[0]) if names else ""),
        cache_logger_on_first_use=True,
    )
    handler = _RecordHandler()
    handler.setFormatter(
        structlog.stdlib.ProcessorFormatter(
            processors=[structlog.stdlib.ProcessorFormatter.remove_processors_meta, _OUTPUT.render],
            foreign_pre_chain=shared,
        )
    )
    root = logging.getLogger()
    for old in [h for h in root.handlers if isinstance(h, _RecordHandler)]:
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(max(level, LIBRARY_LEVEL))
    logging.captureWarnings(True)  # a Python warning is a record of logger py.warnings, not a line of its own


def stderr_is_journal() -> bool:
    """Whether file descriptor 2 is the stream systemd connected to the journal: `JOURNAL_STREAM` names
    its device and inode (systemd.exec(5)); a child whose stderr was redirected inherits the variable
    but not the stream, so the two are compared."""
    device, _, inode = os.environ.get("JOURNAL_STREAM", "").partition(":")
    try:
        stat = os.fstat(2)
    except OSError:
        return False
    return device.isdigit() and inode.isdigit() and (stat.st_dev, stat.st_ino) == (int(device), int(inode))


def priority_prefix(level: str) -> str:
    """What starts a line of this level on stderr: its sd-daemon priority where stderr is the journal's."""
    return f"<{JOURNAL_PRIORITIES.get(level, 6)}>" if _OUTPUT.journal_priority else ""


def log_to_file(file: TextIO | None, on_stderr: bool = True) -> None:
    """Send every log line to `file` as JSON too (None: to no file), and to stderr only if `on_stderr`."""
    with _OUTPUT.lock:
        _OUTPUT.file, _OUTPUT.on_stderr = file, on_stderr


def wrap_foreign_output() -> None:
    """Make what libraries print straight to file descriptors 1 and 2 (ur-rtde's C++ writes there,
    unasked) JSON events too, so that every line of the daemon's log is one: the log itself goes on
    to the original stderr, and a reader turns each foreign line into a `library_output` event."""
    log_stream = os.fdopen(os.dup(2), "w", buffering=1)
    read_end, write_end = os.pipe()
    os.dup2(write_end, 1)
    os.dup2(write_end, 2)
    os.close(write_end)
    sys.stdout = sys.stderr = log_stream
    library = structlog.get_logger("library")

    def relay() -> None:
        with os.fdopen(read_end, errors="replace") as lines:
            for line in lines:
                if line.strip():
                    library.warning("library_output", line=line.rstrip())

    threading.Thread(target=relay, name="library-output", daemon=True).start()
