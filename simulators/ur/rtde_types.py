"""The RTDE variable table: which type each name has and how its value is packed on the wire.

Names and types follow UR's RTDE guide for e-Series controllers (5.x). Register names are generated
(input/output int, double and bit registers 0-47 and 64-127); a name outside the table is answered
NOT_FOUND, as the controller does.
"""

from __future__ import annotations

import re
import struct

FORMATS = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}

_VECTOR6D = """target_q target_qd target_qdd target_current target_moment actual_q actual_qd actual_current
actual_current_window actual_current_as_torque joint_control_output actual_TCP_pose actual_TCP_speed actual_TCP_force
target_TCP_pose target_TCP_speed tcp_offset actual_TCP_acceleration target_TCP_acceleration joint_temperatures
actual_joint_voltage ft_raw_wrench wrench_calc_from_currents payload_inertia target_base_acceleration
target_base_wrench external_force_torque"""
_VECTOR3D = "actual_tool_accelerometer elbow_position elbow_velocity payload_cog target_gravity"
_DOUBLE = """timestamp actual_execution_time target_execution_time speed_scaling target_speed_fraction actual_momentum
actual_main_voltage actual_robot_voltage actual_robot_current standard_analog_input0 standard_analog_input1
standard_analog_output0 standard_analog_output1 io_current actual_robot_energy_consumed
actual_robot_braking_energy_dissipated euromap67_24V_voltage euromap67_24V_current tool_analog_input0
tool_analog_input1 tool_output_current tool_temperature tcp_force_scalar joint_position_deviation_ratio
collision_detection_ratio payload speed_slider_fraction standard_analog_output_0 standard_analog_output_1"""
_UINT64 = """actual_digital_input_bits actual_configurable_digital_input_bits actual_digital_output_bits
actual_configurable_digital_output_bits control_step"""
_UINT32 = """runtime_state robot_status_bits safety_status_bits analog_io_types euromap67_input_bits
euromap67_output_bits
tool_mode tool_analog_input_types script_control_line output_bit_registers0_to_31 output_bit_registers32_to_63
speed_slider_mask input_bit_registers0_to_31 input_bit_registers32_to_63"""
_INT32 = "robot_mode safety_mode safety_status encoder0_raw encoder1_raw tool_output_voltage time_scale_source"
_UINT8 = """tool_output_mode tool_digital_output0_mode tool_digital_output1_mode standard_digital_output_mask
standard_digital_output configurable_digital_output_mask configurable_digital_output standard_analog_output_mask
standard_analog_output_type tool_digital_output_mask tool_digital_output"""

TYPES: dict[str, str] = {}
for _type, _names in (
    ("VECTOR6D", _VECTOR6D),
    ("VECTOR3D", _VECTOR3D),
    ("DOUBLE", _DOUBLE),
    ("UINT64", _UINT64),
    ("UINT32", _UINT32),
    ("INT32", _INT32),
    ("UINT8", _UINT8),
):
    TYPES.update(dict.fromkeys(_names.split(), _type))
TYPES["joint_mode"] = "VECTOR6INT32"

REGISTER_COUNT = 48
_REGISTER = re.compile(r"(input|output)_(int|double|bit)_register_(\d+)$")
_REGISTER_TYPES = {"int": "INT32", "double": "DOUBLE", "bit": "BOOL"}


def register(name: str) -> tuple[str, str, int] | None:
    """(direction, kind, index) of a register name, or None for any other name."""
    match = _REGISTER.match(name)
    if match is None:
        return None
    direction, kind, index = match.group(1), match.group(2), int(match.group(3))
    valid = 64 <= index <= 127 if kind == "bit" else 0 <= index < REGISTER_COUNT
    return (direction, kind, index) if valid else None


def type_of(name: str) -> str:
    """The RTDE type of a variable, or NOT_FOUND."""
    found = register(name)
    if found is not None:
        return _REGISTER_TYPES[found[1]]
    return TYPES.get(name, "NOT_FOUND")


def packer(types: list[str]) -> struct.Struct:
    """The big-endian struct that packs one data package's fields in recipe order."""
    return struct.Struct(">" + "".join(FORMATS[t] for t in types))


def flatten(types: list[str], values: list[object]) -> list[object]:
    """Values as struct.pack wants them: vectors spread into their elements."""
    flat: list[object] = []
    for kind, value in zip(types, values, strict=True):
        if kind.startswith("VECTOR"):
            flat.extend(value)  # type: ignore[arg-type]  # a VECTOR field's value is a sequence
        else:
            flat.append(value)
    return flat


def group(types: list[str], flat: tuple[object, ...]) -> list[object]:
    """The inverse of flatten: unpacked elements gathered back into one value per field."""
    values: list[object] = []
    i = 0
    for kind in types:
        width = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}.get(kind, 1)
        values.append(list(flat[i : i + width]) if width > 1 else flat[i])
        i += width
    return values
