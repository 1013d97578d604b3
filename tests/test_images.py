"""The folder of failed captures: PNG files that read back, pruned by age and size, a write failure an error."""

from __future__ import annotations

import os
import time

import cv2
import numpy as np
import pytest

from cell.alarms import JournalError
from cell.images import ImageFolder


def _picture(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (120, 160, 3), dtype=np.uint8)


def test_a_saved_capture_reads_back_as_the_same_picture(tmp_path) -> None:
    folder = ImageFolder(tmp_path / "failed")
    relative = folder.save("wicket-pin A/1", _picture(1))
    assert "/" not in relative.split("/", 1)[1]  # the name cannot make folders
    assert np.array_equal(cv2.imread(str(tmp_path / "failed" / relative)), _picture(1))
    assert folder.files() == [tmp_path / "failed" / relative]


def test_retention_deletes_by_age_then_the_oldest_over_the_size_cap(tmp_path) -> None:
    folder = ImageFolder(tmp_path / "failed")
    saved = [folder.save(f"shot-{n}", _picture(n)) for n in range(6)]
    old = tmp_path / "failed" / saved[0]
    os.utime(old, (time.time() - 3 * 86400, time.time() - 3 * 86400))
    assert folder.prune(max_age_s=86400, max_bytes=10**9) == 1 and not old.exists()
    each = (tmp_path / "failed" / saved[1]).stat().st_size
    assert folder.prune(max_age_s=86400, max_bytes=int(2.5 * each)) == 3
    assert [p.name for p in folder.files()] == [os.path.basename(s) for s in saved[4:]]


def test_a_capture_that_cannot_be_written_is_a_journal_error(tmp_path) -> None:
    (tmp_path / "failed").write_text("a file where the folder should be")
    with pytest.raises(JournalError, match="cannot be written"):
        ImageFolder(tmp_path / "failed").save("overview-1", _picture(0))


def test_the_daemons_retention_keeps_the_journal_and_the_images_within_their_caps(tmp_path) -> None:
    from cell.config import Retention
    from cell.daemon import prune
    from cell.journal import Journal

    journal, folder = Journal(tmp_path / "journal.sqlite"), ImageFolder(tmp_path / "failed")
    for seq in range(1, 30):
        pallet = journal.pallet_started(plc_seq=seq)
        for n in range(40):
            journal.capture(pallet, f"overview-{n}", np.eye(4), {}, "z" * 2000)
        journal.pallet_ended(pallet, "complete")
    for n in range(8):
        folder.save(f"shot-{n}", _picture(n))
    prune(journal, folder, Retention(journal_max_mb=0.3, images_max_mb=0.1))
    assert journal.size_bytes() <= 0.3e6 + 8192 and folder.size_bytes() <= 0.1e6
    assert journal.rows("pallets")[-1]["plc_seq"] == 29 and folder.files()  # the newest are kept
