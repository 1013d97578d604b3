"""What vision raises: a file it reads is invalid, an image yields nothing it can trust.

vision imports nothing of the project's other packages, so these carry no alarm code: the cell's
alarm table (cell/alarms.py) gives each its code where it reaches the PLC.
"""

from __future__ import annotations


class ConfigError(Exception):
    """A configuration file is missing, unreadable or invalid.

    The message names the file, the key and what was expected.
    """

    def __init__(self, path: str, key: str, expected: str) -> None:
        self.path = path
        self.key = key
        self.expected = expected
        where = f"{path}: {key}" if key else path
        super().__init__(f"{where}: {expected}")


class RecipeError(ConfigError):
    """A recipe file is invalid or clashes with another recipe."""


class CalibrationError(Exception):
    """The reference marker is not where cell.yaml puts it: the camera or the hand-eye transform is off."""


class OpticsError(Exception):
    """An optics plan asked of values no lens has (a focal length of zero, an object inside the focal
    length, ...): the message names the option. Never reaches the PLC: it is a planning tool's."""


class VisionError(Exception):
    """An image cannot be analysed (empty, wrong size, nothing found where something must be)."""


class PinNotFound(VisionError):
    """A wicket's pin was not found, after the re-shoots its policy allows."""


class MarkerUnreadable(VisionError):
    """A marker was seen that names no known recipe (damaged, or a type this cell has no recipe for)."""
