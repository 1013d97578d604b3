"""Digital-twin checks, run by tests/test_twin.py inside a private network namespace.

Through the real clients only: ur-rtde (the cell's UR driver) moves the arm over a known pin, the
GigE driver captures, the vision measures; then the gripper takes a wicket on its true gripping
points and hangs it on the conveyor's holders. Prints one JSON object of observations.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
from pymodbus.client import ModbusTcpClient

from drivers.camera import CameraSettings, RingLight
from drivers.gige import GigECamera
from drivers.gripper import PinGripper
from drivers.plc_interface import ZONE_CONVEYOR_CLEAR, ZONE_PALLET_CLEAR, address
from drivers.ur import URRobot
from simulators.cell.twin import HOST, PLC_CONTROL_PORT, TWIN_CONTROL_PORT
from simulators.control import SimulatorControl
from simulators.netns import private
from simulators.process import simulator
from simulators.scene.views import view_over
from vision.config import SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.geometry import apply_transform, invert_transform, make_transform, unit
from vision.pins import measure_pins

HOLDERS_MID = (565.0, -900.0, 450.0)  # the twin's conveyor holders (simulators/cell/world.py CellLayout)


def graspable(wicket: dict) -> float:
    """How hard the wicket is to take in one tool pose, as a share of the tolerances (below 1: it can be)."""
    g0, g1 = (np.array(p["grip_point_mm"]) for p in wicket["pins"])
    apart, spacing = float(np.linalg.norm(g0 - g1)), wicket["finger_spacing_mm"]  # fixed, or the axis' travel
    low, high = spacing if isinstance(spacing, list) else (spacing, spacing)
    finger_error = max(0.0, low - apart, apart - high) / 2
    tilt = max(np.degrees(np.arccos(min(1.0, p["axis"][2]))) for p in wicket["pins"])
    return max(finger_error / 5.0, tilt / 10.0)


def move_to(robot: URRobot, T_base_flange: np.ndarray) -> None:
    joints = robot.inverse_kinematics(T_base_flange)
    assert joints is not None, "the twin's pose is out of reach"
    robot.move_joints(joints, 2.0, 3.0)


def main() -> int:
    assert private(), "run me inside unshare -n"
    out: dict[str, object] = {}
    with simulator("cell", "--speedup", "5"):
        twin = SimulatorControl(HOST, TWIN_CONTROL_PORT)
        truth = twin.request("truth")
        T_base_pallet = np.array(truth["T_base_pallet"])
        T_flange_camera = np.array(truth["T_flange_camera"])
        T_flange_tcp = np.array(truth["T_flange_tcp"])
        robot = URRobot("127.0.0.1")
        robot.connect()
        camera = GigECamera("127.0.0.1")
        camera.open()
        camera.configure(CameraSettings(exposure_us=10_000, gain=0, region=(0, 0, 1600, 1200)))
        model = load_camera(WIDE_CAMERA)
        top = min(
            (w for w in truth["wickets"] if w["layer"] == max(v["layer"] for v in truth["wickets"])), key=graspable
        )
        pin = np.array(top["pins"][0]["top_center_mm"])
        T_pallet_camera = view_over(pin, 300.0)
        move_to(robot, T_base_pallet @ T_pallet_camera @ invert_transform(T_flange_camera))
        steady = robot.wait_steady(5.0)
        light = RingLight(robot, 0)
        frame = light.capture(camera, 10.0)
        T_pallet_camera_seen = invert_transform(T_base_pallet) @ steady.T_base_tool @ T_flange_camera
        measured = measure_pins(frame.image, model)
        centred = min(measured, key=lambda p: abs(p.pixel[0] - 800) + abs(p.pixel[1] - 600)) if measured else None
        out["measure"] = {
            "pins": len(measured),
            "error_mm": None
            if centred is None
            else (apply_transform(T_pallet_camera_seen, centred.top_center_mm) - pin).tolist(),
            "light_off_after": not bool(robot._call("receive", "getActualDigitalOutputBits") & 1),
        }
        # Grip the wicket on its true gripping points, fingers along its pin line.
        g0, g1 = (np.array(p["grip_point_mm"]) for p in top["pins"])
        x = unit(g0 - g1)  # the fingers' line through both gripping points: the tool tilts to meet them
        z = unit(np.array([0.0, 0.0, -1.0]) + x[2] * x)  # as near straight down as that allows
        T_pallet_tcp = make_transform(np.column_stack([x, np.cross(z, x), z]), (g0 + g1) / 2)
        camera_at = apply_transform(T_pallet_tcp @ invert_transform(T_flange_tcp), T_flange_camera[:3, 3])
        if abs(camera_at[1] - 365.0) > abs(T_pallet_tcp[1, 3] - 365.0):  # the camera would lean toward a wall
            T_pallet_tcp = T_pallet_tcp @ np.diag([-1.0, -1.0, 1.0, 1.0])  # the tool turned round: it leans inward
        above = T_pallet_tcp.copy()
        above[2, 3] += 150.0
        gripper = PinGripper(robot)
        move_to(robot, T_base_pallet @ above @ invert_transform(T_flange_tcp))
        move_to(robot, T_base_pallet @ T_pallet_tcp @ invert_transform(T_flange_tcp))
        out["close_s"] = gripper.close()
        after = twin.request("truth")
        out["grip"] = after["grips"][-1]
        out["still_on_pallet"] = any(w["index"] == top["index"] for w in after["wickets"])
        move_to(robot, T_base_pallet @ above @ invert_transform(T_flange_tcp))
        lifted = above.copy()
        lifted[2, 3] = 500.0  # over the walls before the joint move across them
        move_to(robot, T_base_pallet @ lifted @ invert_transform(T_flange_tcp))
        # Tell the line which wicket comes, as the cell's PLC link does, and wait for its holders.
        plc = ModbusTcpClient("127.0.0.1", port=502, timeout=2, retries=0)
        plc.connect()
        number = load_recipes(SHIPPED_RECIPES).by_name(top["recipe"]).number
        plc.write_registers(address("zones"), [ZONE_PALLET_CLEAR | ZONE_CONVEYOR_CLEAR, number], device_id=1)
        deadline = time.monotonic() + 15.0
        while plc.read_holding_registers(address("holder_spacing_ds"), count=1, device_id=1).registers[0] == 0:
            assert time.monotonic() < deadline, "the line did not set its holders"
            time.sleep(0.05)
        plc.write_registers(address("zones"), [ZONE_PALLET_CLEAR], device_id=1)  # into the conveyor zone
        # Hang it on the holders, long side out: the marker's y (the wicket's length) away from the robot.
        holders_mid = np.array(HOLDERS_MID)
        T_pallet_marker = np.array(top["T_pallet_marker"])
        tops_mid = (np.array(top["pins"][0]["top_center_mm"]) + np.array(top["pins"][1]["top_center_mm"])) / 2
        out_turn = np.diag([-1.0, -1.0, 1.0])
        mid_in_marker = apply_transform(invert_transform(T_pallet_marker), tops_mid)
        T_marker_release = make_transform(out_turn, holders_mid - out_turn @ mid_in_marker)
        T_release = T_marker_release @ invert_transform(T_pallet_marker) @ T_pallet_tcp
        over = T_release.copy()
        over[2, 3] += 100.0
        move_to(robot, T_base_pallet @ over @ invert_transform(T_flange_tcp))
        move_to(robot, T_base_pallet @ T_release @ invert_transform(T_flange_tcp))
        out["open_s"] = gripper.open()
        final = twin.request("truth")
        out["deliveries"] = final["deliveries"]
        out["drops"] = final["drops"]
        # Drive the tool into a pallet wall: the twin stops the arm as the controller's safety would.
        move_to(robot, T_base_pallet @ over @ invert_transform(T_flange_tcp))
        inside = make_transform(np.diag([1.0, -1.0, -1.0]), [100.0, 365.0, 500.0])  # over the pallet, clear of all
        move_to(robot, T_base_pallet @ inside @ invert_transform(T_flange_tcp))
        wall = make_transform(np.diag([1.0, -1.0, -1.0]), [-15.0, 365.0, 200.0])
        try:
            robot.move_linear(T_base_pallet @ wall @ invert_transform(T_flange_tcp), 250.0, 1000.0)
            out["wall"] = "no stop"
        except Exception as error:  # the driver's error kind is what the test judges
            out["wall"] = type(error).__name__
        out["collisions"] = twin.request("truth")["collisions"]
        robot.recover()
        out["recovered"] = robot.safety().ready
        # The PLC brings a new pallet once the robot is clear of the pallet zone: the twin's world follows.
        plc.write_registers(address("zones"), [ZONE_PALLET_CLEAR | ZONE_CONVEYOR_CLEAR], device_id=1)
        SimulatorControl(HOST, PLC_CONTROL_PORT).request("pallet", action="arrive")
        deadline = time.monotonic() + 15.0
        while twin.request("truth")["pallets"] < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        after_exchange = twin.request("truth")
        out["pallets"] = after_exchange["pallets"]
        out["new_pallet_wickets"] = len(after_exchange["wickets"])
        plc.close()
        camera.close()
        robot.close()
        twin.close()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
