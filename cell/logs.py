"""Logging for every command: structlog events on stderr, readable on a terminal, JSON lines otherwise.

Stdout stays for what a command prints (tables, JSON), so `--json` output is never mixed with logs.
"""

from __future__ import annotations

import logging
import sys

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


class _Stderr:
    """Whatever sys.stderr is at each write: a stream swapped since (a test's capture) is never written closed."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()
