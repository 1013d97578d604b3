"""Which frame a GigE capture takes, when triggers sent again leave frames owed: the driver's bookkeeping of
the camera's frame ids, over a scripted stream that delivers the frames a camera would, in its order. (The
real camera simulator's stall and packet-loss runs are in test_gige.py; the moment an owed frame comes there
is a matter of chance, here it is set.)"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from typing import Any

import numpy as np

from drivers.camera import CameraSettings
from drivers.gige import BLOCK_IDS, STREAM_COUNTS, GigECamera, _aravis

Aravis = _aravis()


class Buffer:
    """One frame as the stream hands it over: its id, whole, and an image that tells which trigger made it."""

    def __init__(self, frame_id: int, trigger: int) -> None:
        self.frame_id, self.image = frame_id, np.full((2, 3), trigger, np.uint8)

    def get_frame_id(self) -> int:
        return self.frame_id

    def get_status(self) -> Any:
        return Aravis.BufferStatus.SUCCESS

    def get_data(self) -> bytes:
        return self.image.tobytes()

    def get_image_height(self) -> int:
        return 2

    def get_image_width(self) -> int:
        return 3

    def get_timestamp(self) -> int:
        return 1


class ScriptedCamera:
    """A camera that numbers the frames it sends one after the other (as GVSP block ids), loses the
    triggers it is told to, and whose frames come one empty wait after their trigger (a render time)."""

    def __init__(self, first_id: int, lost: set[int]) -> None:
        self.next_id, self.lost, self.triggers = first_id, lost, 0
        self.on_the_way: deque[Buffer] = deque()  # sent, not yet arrived
        self.arrived: deque[Buffer] = deque()

    def software_trigger(self) -> None:
        self.triggers += 1
        if self.triggers in self.lost:
            return
        self.on_the_way.append(Buffer(self.next_id, self.triggers))
        self.next_id = self.next_id % BLOCK_IDS + 1

    # the stream
    def try_pop_buffer(self) -> Buffer | None:
        return self.arrived.popleft() if self.arrived else None

    def timeout_pop_buffer(self, _timeout_us: int) -> Buffer | None:
        if self.arrived:
            return self.arrived.popleft()
        self.arrived.extend(self.on_the_way)  # the next wait finds them
        self.on_the_way.clear()
        return None

    def push_buffer(self, _buffer: Buffer) -> None: ...


def driver(camera: ScriptedCamera, control_lost_at: set[int]) -> GigECamera:
    """The GigE driver on the scripted camera; `control_lost_at`: its checks of control (0 at the first
    capture's start, then one at each empty wait and each capture's start) at which it finds the camera
    had dropped it, and takes it back."""
    gige = GigECamera("127.0.0.1")
    gige._camera, gige._stream = camera, camera
    gige.settings = CameraSettings(exposure_us=1000, gain=0, region=(0, 0, 3, 2))
    checks: Iterator[int] = iter(range(10**6))
    gige._keep_control = lambda: next(checks) in control_lost_at  # type: ignore[method-assign]
    gige._stream_counts = lambda: (0,) * len(STREAM_COUNTS)  # type: ignore[method-assign]
    return gige


def test_a_frame_of_a_trigger_sent_again_that_comes_late_is_not_the_next_captures() -> None:
    camera = ScriptedCamera(first_id=10, lost=set())
    gige = driver(camera, control_lost_at={1})  # at the first capture's first empty wait
    first = gige.capture(5.0)
    assert (first.frame_id, int(first.image[0, 0])) == (10, 1) and camera.triggers == 2
    second = gige.capture(5.0)  # trigger 2's frame comes only now, before trigger 3's
    assert (second.frame_id, int(second.image[0, 0])) == (12, 3)
    assert gige.statistics()["owed_frames"] == 1


def test_an_owed_frame_whose_trigger_was_lost_is_the_captures_own_taken_after_one_more_trigger() -> None:
    camera = ScriptedCamera(first_id=10, lost={2})  # the trigger sent again never reached the camera
    gige = driver(camera, control_lost_at={1})
    assert gige.capture(5.0).frame_id == 10
    second = gige.capture(5.0)  # trigger 3's frame carries the id trigger 2's would have had: doubted
    assert int(second.image[0, 0]) == 4 and second.frame_id == 12 and camera.triggers == 4


def test_owed_frame_ids_run_round_past_the_last_block_id() -> None:
    camera = ScriptedCamera(first_id=BLOCK_IDS, lost=set())
    gige = driver(camera, control_lost_at={1})
    assert gige.capture(5.0).frame_id == BLOCK_IDS
    second = gige.capture(5.0)
    assert (second.frame_id, int(second.image[0, 0])) == (2, 3)
