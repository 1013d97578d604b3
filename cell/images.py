"""The folder of failed captures: each capture that did not give what it was taken for, saved as a
PNG with what the vision found drawn in, so a person can see why (its path is in the journal).

One subfolder per day; retention deletes the oldest files by age and while the folder is larger than
its cap. A file that cannot be written (the disk is full) is the cell's JournalError, like a journal
record that cannot be written.
"""

from __future__ import annotations

import re
import time
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np

from cell.alarms import JournalError


class ImageFolder:
    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)

    def save(self, name: str, picture: np.ndarray) -> str:
        """Write the picture; its path relative to the folder."""
        now = datetime.now(UTC)
        relative = (
            Path(now.strftime("%Y-%m-%d")) / f"{now.strftime('%H%M%S-%f')}-{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}.png"
        )
        path = self.folder / relative
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            ok, encoded = cv2.imencode(".png", picture)
            if not ok:
                raise OSError("PNG encoding failed")
            path.write_bytes(encoded.tobytes())
        except OSError as error:
            if path.is_file():
                path.unlink()  # no half-written file left behind
            raise JournalError(f"failed capture {path}: cannot be written: {error}") from error
        return str(relative)

    def file(self, relative: str) -> Path | None:
        """A saved capture by its path relative to the folder, as the journal keeps it; None for any path
        that is not a PNG inside the folder (the HTTP server serves only these)."""
        folder = self.folder.resolve()
        path = (folder / relative).resolve()
        return path if path.suffix == ".png" and path.is_relative_to(folder) and path.is_file() else None

    def files(self) -> list[Path]:
        """Every saved capture, oldest first."""
        return sorted(self.folder.glob("*/*.png")) if self.folder.exists() else []

    def size_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.files())

    def prune(self, max_age_s: float, max_bytes: int) -> int:
        """Delete files older than `max_age_s`, then the oldest while the folder is larger than `max_bytes`;
        empty day folders go too. How many files went."""
        files = self.files()
        sizes = [p.stat().st_size for p in files]
        total, cutoff, deleted = sum(sizes), time.time() - max_age_s, 0
        for path, size in zip(files, sizes, strict=True):
            if total <= max_bytes and path.stat().st_mtime >= cutoff:
                break
            path.unlink(missing_ok=True)
            total, deleted = total - size, deleted + 1
        for day in self.folder.glob("*/") if self.folder.exists() else []:
            if day.is_dir() and not any(day.iterdir()):
                day.rmdir()
        return deleted
