"""Logging for every command: structlog events on stderr, readable on a terminal, JSON lines otherwise.

Stdout stays for what a command prints (tables, JSON), so `--json` output is never mixed with logs.
"""

from __future__ import annotations

import logging
import os
import sys
import threading

import structlog


def configure_logging(level: int = logging.INFO, json: bool | None = None) -> None:
    """`json` None: JSON unless stderr is a terminal; the daemon always logs JSON (for the journal of systemd)."""
    as_json = not sys.stderr.isatty() if json is None else json
    renderer = structlog.processors.JSONRenderer() if as_json else structlog.dev.ConsoleRenderer()
    structlog.configure(
        processors=[
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(level),
        logger_factory=structlog.PrintLoggerFactory(file=_Stderr()),  # type: ignore[arg-type]  # a TextIO in all it uses
        cache_logger_on_first_use=True,
    )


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


class _Stderr:
    """Whatever sys.stderr is at each write: a stream swapped since (a test's capture) is never written closed."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()
