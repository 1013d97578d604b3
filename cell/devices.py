"""The cell's devices built from cell.yaml, in one place: the PLC link, the arm and the camera. The
controller and the calibrations are handed them (connected by whoever uses them), so a bench, a test
or another make of device can hand in others behind the same interfaces."""

from __future__ import annotations

from dataclasses import dataclass

from cell.config import CellConfig
from drivers.camera import Camera
from drivers.gige import GigECamera
from drivers.plc import PlcLink, PlcSettings, RegisterClient
from drivers.robot import Robot
from drivers.ur import URRobot
from drivers.v4l2 import V4L2Camera


@dataclass(frozen=True)
class Devices:
    plc: PlcLink
    robot: Robot
    camera: Camera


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


def devices_of(config: CellConfig) -> Devices:
    return Devices(plc_of(config), robot_of(config), camera_of(config))
