"""The GigE camera driver (Aravis) against the GigE camera simulator, inside a private network namespace."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from tests.sims import ROOT, require_private_namespace, run_privately

FRAME_BYTES = 1600 * 1200  # Mono8


def test_a_process_without_cap_net_raw_gets_whole_frames_through_a_socket_buffer_sized_to_them() -> None:
    """The cell under systemd runs as its own user; should it lack CAP_NET_RAW (the unit gives it), Aravis falls
    back to a UDP socket, which the driver asks to buffer a whole frame. Root's packet socket is taken away
    here by dropping the capability from the process's bounding set."""
    rmem_max = int(open("/proc/sys/net/core/rmem_max").read())
    udp = run_privately(
        "tests.gige_checks",
        "udp",
        "udp",
        timeout_s=300,
        prefix=("setpriv", "--inh-caps=-net_raw", "--bounding-set=-net_raw"),
    )["udp"]
    assert udp["socket_buffer_auto"]
    if rmem_max < FRAME_BYTES:
        pytest.skip(
            f"net.core.rmem_max is {rmem_max} here, less than a frame: deploy/99-wicket-cell-gige.conf raises it"
        )
    assert udp["shapes"] == [[1200, 1600]] * 3


@pytest.fixture(scope="module")
def observed() -> dict:
    return run_privately("tests.gige_checks", "full", timeout_s=300)


def test_frames_are_the_rendered_scene_one_per_trigger(observed) -> None:
    full = observed["full"]
    assert full["shape"] == [1200, 1600] and full["matches"]
    assert full["served"] == 3  # three triggers, three frames
    assert full["ids"] == list(range(full["ids"][0], full["ids"][0] + 3))
    assert 60 < full["mean"] < 230  # a lit pallet, not a blank buffer


def test_the_control_channel_is_answered_while_a_frame_renders(observed) -> None:
    """The render runs beside the camera's thread, never on it: a capture of a new pose (a render of the better
    part of a second) leaves register reads answered all along, where a render on that thread holds them."""
    during = observed["during_render"]
    assert during["captured"] == [[1200, 1600]]
    assert during["reads_while_rendering"] >= 1000  # thousands beside the render; tens with the render on its thread


def test_settings_round_trip_to_the_camera(observed) -> None:
    region = observed["region"]
    assert region["taken"] == [4000.0, 3.0, [96, 48, 800, 600]]
    saw = region["sim_saw"]
    assert (saw["exposure_us"], saw["gain"], saw["x"], saw["y"], saw["width"], saw["height"]) == (
        4000,
        3,
        96,
        48,
        800,
        600,
    )
    assert region["shape"] == [600, 800] and region["matches"]


def test_the_scene_is_dark_without_the_ring_light(observed) -> None:
    assert observed["dark_mean"] < 0.1 * observed["full"]["mean"]


def test_loss_statistics_under_injected_packet_loss(observed) -> None:
    clean = observed["clean_statistics"]
    assert clean["incomplete"] == 0 and clean["missing_packets"] == 0 and clean["timeouts"] == 0
    lossy = observed["lossy"]
    assert lossy["captured"] == 8  # every capture still delivered a complete frame
    assert lossy["statistics"]["incomplete"] > 0 and lossy["statistics"]["missing_packets"] > 0


def test_a_capture_that_times_out_says_whether_frames_came_and_how_incomplete(observed) -> None:
    nothing, broken = observed["timeouts"]["1.0"], observed["timeouts"]["0.3"]
    assert "no complete frame within 1 s (in that time 0 incomplete frames, 0 unacknowledged triggers" in nothing
    assert nothing.endswith(", 0 packets missing)")
    incomplete, missing = re.search(r"(\d+) incomplete frames, .* (\d+) packets missing", broken).groups()
    assert int(incomplete) > 0 and int(missing) > 0


def test_a_camera_that_dropped_the_driver_after_a_stall_is_taken_back_and_triggered_again(observed) -> None:
    stall = observed["stall"]
    assert stall["shapes"] == [[1200, 1600], [1200, 1600]] and stall["matches"]
    # the drop seen, by whichever capture first asked the camera (the count is since the camera was opened)
    assert stall["statistics"]["control_regained"] > stall["regained_before"]


def test_one_stream_port_through_new_settings_and_control_taken_back(observed) -> None:
    """A new stream would be a new port, and a camera that missed the stop and start goes on sending to the old one."""
    first, after_region, after_regain = observed["stream_ports"]
    assert first > 0 and first == after_region == after_regain


def test_a_camera_another_controller_holds_is_waited_for_then_refused(observed) -> None:
    assert "another controller has held the camera for 1 s" in observed["while_held"]
    assert observed["after_release"] == [1200, 1600]  # once the hold ended, the camera was taken


def test_bench_camera_reports_trigger_to_numpy_latency() -> None:
    require_private_namespace()
    result = subprocess.run(
        [sys.executable, "-m", "cell.cli", "bench", "camera", "--frames", "5", "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout)
    assert report["frames"] == 5 and report["packet_size"] == 8192 and report["image_px"] == [1600, 1200]
    assert 0 < report["median_ms"] <= report["p95_ms"] and report["incomplete"] == 0
