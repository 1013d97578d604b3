"""The one error hierarchy of the project.

It lives in `vision` because every other package may import `vision` but `vision` imports none of
them. Each error that can reach the PLC carries an alarm code.
"""

from __future__ import annotations


class CellError(Exception):
    """Base of every error the cell raises on purpose; `alarm` is the code shown to the PLC."""

    alarm: int = 1


class ConfigError(CellError):
    """A configuration file is missing, unreadable or invalid.

    The message names the file, the key and what was expected.
    """

    alarm = 10

    def __init__(self, path: str, key: str, expected: str) -> None:
        self.path = path
        self.key = key
        self.expected = expected
        where = f"{path}: {key}" if key else path
        super().__init__(f"{where}: {expected}")


class RecipeError(ConfigError):
    """A recipe file is invalid or clashes with another recipe."""

    alarm = 11


class VisionError(CellError):
    """An image cannot be analysed (empty, wrong size, nothing found where something must be)."""

    alarm = 30
