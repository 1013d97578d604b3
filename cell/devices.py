"""The cell's devices built from cell.yaml, in one place: the PLC link, the arm, the camera and, where the
gripper has one, its pitch axis. The
controller and the calibrations are handed them (connected by whoever uses them), so a bench, a test
or another make of device can hand in others behind the same interfaces."""

from __future__ import annotations

from dataclasses import dataclass

from cell.config import CellConfig
from drivers.camera import Camera
from drivers.gige import GigECamera
from drivers.pitch_axis import AxisSettings, Cia402Axis, PitchAxis
from drivers.plc import PlcLink, PlcSettings, RegisterClient
from drivers.robot import Robot
from drivers.ur import URRobot
from drivers.v4l2 import V4L2Camera


@dataclass(frozen=True)
class Devices:
    plc: PlcLink
    robot: Robot
    camera: Camera
    axis: PitchAxis | None = None


def plc_of(config: CellConfig, client: RegisterClient | None = None) -> PlcLink:
    """`client`: how the registers are reached, if not by Modbus TCP to cell.yaml's host."""
    plc = config.file.devices.plc
    settings = PlcSettings(
        plc.host, plc.port, base=plc.base, poll_hz=plc.poll_hz, heartbeat_timeout_s=plc.heartbeat_timeout_s
    )
    return PlcLink(settings, client)


def robot_of(config: CellConfig) -> URRobot:
    robot = config.file.devices.robot
    return URRobot(robot.host, model=robot.model)


def camera_of(config: CellConfig) -> Camera:
    device = config.file.devices.camera
    if device.kind == "gige":
        return GigECamera(device.address, packet_size=device.packet_size)
    return V4L2Camera(device.address)


def axis_of(config: CellConfig, client: object | None = None) -> Cia402Axis | None:
    """The gripper's pitch axis, if cell.yaml has one; `client`: its registers, if not by Modbus TCP."""
    axis = config.file.devices.pitch_axis
    if axis is None:
        return None
    settings = AxisSettings(
        axis.host,
        axis.port,
        travel_mm=axis.travel_mm,
        speed_mm_s=axis.speed_mm_s,
        acceleration_mm_s2=axis.acceleration_mm_s2,
        homing_speed_mm_s=axis.homing_speed_mm_s,
    )
    return Cia402Axis(settings, client)


def devices_of(config: CellConfig) -> Devices:
    return Devices(plc_of(config), robot_of(config), camera_of(config), axis_of(config))
