"""The cell's configuration, `cell.yaml`: devices, calibration files, cell geometry, motion, policies.

Validated at load: an error names the file, the dotted key and what was expected. Paths inside the
file are relative to the file itself. `config/cell-twin.yaml` is a complete example for the
digital twin.
"""

from __future__ import annotations

import ipaddress
import re
from enum import StrEnum
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from cell.shots import ShotPlan, plan_overview
from vision.camera import CameraModel
from vision.config import load_camera, load_recipes, read_yaml, validation_error
from vision.errors import ConfigError
from vision.recipes import RecipeBook

Matrix4 = tuple[
    tuple[float, float, float, float],
    tuple[float, float, float, float],
    tuple[float, float, float, float],
    tuple[float, float, float, float],
]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _rigid(value: Matrix4) -> Matrix4:
    m = np.asarray(value, dtype=float)
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError("the last row of a 4 x 4 transform must be [0, 0, 0, 1]")
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise ValueError("the upper-left 3 x 3 must be a rotation (orthonormal, determinant +1)")
    return value


class RobotDevice(_Strict):
    host: str
    model: Literal["ur3e", "ur5e", "ur10e", "ur16e"] = "ur10e"


class PlcDevice(_Strict):
    host: str
    port: int = Field(default=502, ge=1, le=65535)
    base: int = Field(default=0, ge=0, le=65535)
    poll_hz: float = Field(default=10.0, ge=10.0)
    heartbeat_timeout_s: float = Field(default=3.0, gt=0)


class CameraDevice(_Strict):
    kind: Literal["gige", "v4l2"] = "gige"
    address: str  # an IP address for GigE, a device path for V4L2
    packet_size: int | None = Field(default=None, ge=576, le=9000)


class PitchAxisDevice(_Strict):
    """The servo drive (CiA 402 over Modbus TCP) that sets the finger spacing (docs/pitch-axis.md)."""

    host: str
    port: int = Field(default=502, ge=1, le=65535)
    travel_mm: tuple[float, float] = (100.0, 700.0)  # the spacings it can set, closed end first
    speed_mm_s: float = Field(default=500.0, gt=0)
    acceleration_mm_s2: float = Field(default=2500.0, gt=0)
    homing_speed_mm_s: float = Field(default=50.0, gt=0)

    @model_validator(mode="after")
    def _travel_rising(self) -> PitchAxisDevice:
        if not 0 < self.travel_mm[0] < self.travel_mm[1]:
            raise ValueError("travel_mm must be [closed end, open end] with 0 < closed < open")
        return self


class Devices(_Strict):
    robot: RobotDevice
    plc: PlcDevice
    camera: CameraDevice
    pitch_axis: PitchAxisDevice | None = None  # none: the fingers are fixed, set for each type at changeover


class ReferenceMarker(_Strict):
    """A marker fixed in the cell at a known pose: the start-up check of camera and hand-eye."""

    dictionary: str = "DICT_4X4_250"
    id: int = Field(ge=0)
    size_mm: float = Field(gt=0)
    T_pallet_marker: Matrix4
    tolerance_mm: float = Field(default=2.0, gt=0)
    tolerance_deg: float = Field(default=0.5, gt=0)

    _rigid = field_validator("T_pallet_marker")(_rigid)


class Teach(_Strict):
    """Where `recipe teach --config` looks for the one wicket an integrator lays out to teach its type: a
    place marked on the pallet (or a table) within the arm's reach, clear of the walls."""

    look_at_mm: tuple[float, float, float]  # pallet frame: the middle of the teach place, at a laid wicket's top
    # the views around the wicket look this far off the vertical, so that they are not all alike (half of them
    # half as far); 10 deg moves the pins' images by tens of pixels and keeps marker and pins in view
    tilt_deg: float = Field(default=10.0, gt=0, le=30)
    distance_mm: float | None = Field(default=None, gt=0)  # None: the first capture distance, as the overview's


class Capture(_Strict):
    first_distance_mm: float = Field(default=650.0, gt=0)
    second_distance_mm: float = Field(default=300.0, gt=0)
    close_up_tilt_deg: float = Field(default=25.0, ge=0, le=45)  # close-ups look this far off the vertical
    exposure_us: float = Field(default=10_000.0, gt=0)
    gain: float = Field(default=0.0, ge=0)
    timeout_s: float = Field(default=5.0, gt=0)
    light_output: int = Field(default=0, ge=0, le=7)


class Gripper(_Strict):
    close_output: int = Field(default=0, ge=0, le=1)
    capture_tolerance_mm: float = Field(default=5.0, gt=0)
    axis_tolerance_deg: float = Field(default=10.0, gt=0)
    # Kept off each tolerance when the cell plans a grip: what the measurement and the arm may be off
    # by (the close-up's gripping point and theta 4.5 sigma are within 0.5 mm and 0.8 deg from 10 deg of tilt on).
    capture_margin_mm: float = Field(default=0.5, ge=0)
    axis_margin_deg: float = Field(default=0.5, ge=0)
    close_timeout_s: float = Field(default=1.0, gt=0)
    open_timeout_s: float = Field(default=1.0, gt=0)
    mass_kg: float = Field(
        default=1.5, gt=0
    )  # the gripper (and camera, light) on the flange: the payload without a wicket
    cog_mm: tuple[float, float, float] = (0.0, 0.0, 90.0)  # its centre of gravity, flange frame
    T_flange_tcp: Matrix4  # the fingers' gripping point in the flange frame
    # The tool's body, for keeping it off the walls: the housing's half width about the flange axis, down
    # to where the fingers leave it (mm below the flange); the fingers' half width; the camera body's.
    housing_radius_mm: float = Field(default=45.0, ge=0)
    finger_root_mm: float = Field(default=110.0, ge=0)
    finger_radius_mm: float = Field(default=9.0, ge=0)
    camera_radius_mm: float = Field(default=28.0, ge=0)

    _rigid = field_validator("T_flange_tcp")(_rigid)

    @model_validator(mode="after")
    def _margins_within_tolerances(self) -> Gripper:
        if self.capture_margin_mm >= self.capture_tolerance_mm or self.axis_margin_deg >= self.axis_tolerance_deg:
            raise ValueError("capture_margin_mm and axis_margin_deg must be smaller than their tolerances")
        return self

    @property
    def planned_tolerances(self) -> tuple[float, float]:
        """The capture (mm) and axis (deg) tolerances a planned grip must keep within: less the margins."""
        return self.capture_tolerance_mm - self.capture_margin_mm, self.axis_tolerance_deg - self.axis_margin_deg


class Speeds(_Strict):
    joint_rad_s: float = Field(default=1.0, gt=0, le=3.14)
    joint_rad_s2: float = Field(default=1.4, gt=0, le=40.0)
    linear_mm_s: float = Field(default=250.0, gt=0, le=3000.0)
    linear_mm_s2: float = Field(default=1200.0, gt=0, le=15000.0)


class Tolerances(_Strict):
    # a close-up is shot again over its pin when the pin stands farther than this from the image centre
    recenter_mm: float = Field(default=10.0, gt=0)
    steady_timeout_s: float = Field(default=5.0, gt=0)
    line_wait_s: float = Field(default=10.0, gt=0)  # for the conveyor or the pallet, before the cell suspends


class Iterations(_Strict):
    recenter_max: int = Field(default=3, ge=1, le=20)
    grip_retries: int = Field(default=1, ge=0, le=5)
    reshoots: int = Field(default=1, ge=0, le=5)


class PinNotFoundPolicy(StrEnum):
    RESHOOT_THEN_SKIP = "reshoot_then_skip"
    SKIP = "skip"
    HOLD = "hold"


class MarkerUnreadablePolicy(StrEnum):
    SKIP = "skip"
    HOLD = "hold"


class GripNotVerifiedPolicy(StrEnum):
    RETRY_THEN_HOLD = "retry_then_hold"
    HOLD = "hold"


class ConveyorNotReadyPolicy(StrEnum):
    SUSPEND = "suspend"  # after line_wait_s
    WAIT = "wait"  # as long as it takes


class UnsuspendPolicy(StrEnum):
    AUTOMATIC = "automatic"  # when the condition clears
    PLC = "plc"  # on the PLC's Unsuspend


class Policies(_Strict):
    pin_not_found: PinNotFoundPolicy = PinNotFoundPolicy.RESHOOT_THEN_SKIP
    marker_unreadable: MarkerUnreadablePolicy = MarkerUnreadablePolicy.SKIP
    grip_not_verified: GripNotVerifiedPolicy = GripNotVerifiedPolicy.RETRY_THEN_HOLD
    conveyor_not_ready: ConveyorNotReadyPolicy = ConveyorNotReadyPolicy.SUSPEND
    unsuspend: UnsuspendPolicy = UnsuspendPolicy.AUTOMATIC


class PalletGeometry(_Strict):
    inner_mm: tuple[float, float] = (1130.0, 730.0)  # inside the walls, x along the long side
    wall_height_mm: float = Field(default=250.0, ge=0)
    transit_clearance_mm: float = Field(default=200.0, gt=0)  # the tool moves between zones this far above the walls
    # One layer of wickets: a layer whose markers stand lower than 1.5 layers above the floor is the
    # bottom one, and no pass follows the one that worked it. None: unknown, a last pass confirms.
    layer_height_mm: float | None = Field(default=None, gt=0)

    @property
    def transit_z_mm(self) -> float:
        return self.wall_height_mm + self.transit_clearance_mm


class Straightening(_Strict):
    """A pin leaning too far from its partner for one grip is pushed upright by a finger first
    (docs/straightening.md). The pins' answer is what pushing some twenty pins of real wickets upright
    by hand and letting go shows: the share of the bend they give back, and where they turn."""

    enabled: bool = False
    springback: float = Field(default=0.25, ge=0, lt=0.9)  # the mean share of a push's bend a pin gives back
    # where a pin turns, below its stack's surface; None: one layer's height (a foot in the base plate)
    pivot_below_surface_mm: float | None = Field(default=None, gt=0)
    pushes_per_wicket: int = Field(default=3, ge=1, le=6)
    max_tilt_deg: float = Field(default=40.0, gt=0, le=80)  # a pin leaning farther is not pushed
    # the other finger stands this much higher than the pushing one (the tool tilted): it stays over the bags
    # while the pushing one goes down to the gripping point's depth among them
    lift_mm: float = Field(default=45.0, ge=0)
    clearance_mm: float = Field(default=6.0, gt=0)  # the finger comes down this far off the pin's head and shaft
    push_speed_mm_s: float = Field(default=60.0, gt=0, le=250.0)


class Holders(_Strict):
    """What the conveyor's two wicket holders take, from their maker's drawing: each pin's top within
    `capture_mm` of its hook across and `height_mm` of it in height, leaning at most `max_tilt_deg` from
    upright. The cell plans each release within these less its margins (what its measurement of the pins
    and its model of how a held pin turns may be off by); a wicket it cannot hang so it leaves on the
    pallet with the reason, rather than drop it beside the line (docs/controller.md, "The release")."""

    capture_mm: float = Field(default=10.0, gt=0)
    height_mm: float = Field(default=15.0, gt=0)
    max_tilt_deg: float = Field(default=15.0, gt=0, le=45)
    margin_mm: float = Field(default=2.0, ge=0)
    margin_deg: float = Field(default=2.0, ge=0)

    @property
    def planned_limits(self) -> tuple[float, float, float]:
        """What a release plan may use: lean (deg), across and height (mm), each less its margin."""
        return (
            self.max_tilt_deg - self.margin_deg,
            self.capture_mm - self.margin_mm,
            self.height_mm - self.margin_mm,
        )

    @model_validator(mode="after")
    def _margins_inside(self) -> Holders:
        if self.margin_mm >= min(self.capture_mm, self.height_mm) or self.margin_deg >= self.max_tilt_deg:
            raise ValueError("the margins must be smaller than what the holders take")
        return self


HOST_PORT = r"([^:\s]+):(\d{1,5})"  # an address to listen on: daemon.http, `wicket-cell run --http`


class Retention(_Strict):
    """How much of the journal and the failed captures is kept; pruned while the cell runs."""

    max_age_days: float = Field(default=90.0, gt=0)
    journal_max_mb: float = Field(default=1024.0, gt=0)
    images_max_mb: float = Field(default=2048.0, gt=0)
    prune_every_s: float = Field(default=600.0, gt=0)
    min_free_mb: float = Field(
        default=500.0, ge=0
    )  # less free space on the state folder's disk: a warning in the status
    journal_reserve_mb: float = Field(
        default=4.0, ge=0
    )  # room kept for the records of work done when the disk fills (0: none)


OPC_TCP = r"opc\.tcp://(\[[0-9A-Fa-f:.]+\]|[^:/\s\[\]]+):(\d{1,5})/?"  # daemon.opcua.endpoint: HOST:PORT, no path


class OpcUa(_Strict):
    """The PackML tags served over OPC UA (cell/opcua.py, docs/daemon.md "PackML over OPC UA"): opt-in.
    On a loopback endpoint it may be open (SecurityPolicy None, anonymous); anywhere else it must be
    secured (Basic256Sha256 with the server's certificate, a user and password): `load_cell` refuses
    it otherwise. The password lives in a file of its own, never in cell.yaml."""

    enabled: bool = False
    endpoint: str = Field(default="opc.tcp://127.0.0.1:4840", pattern=f"^{OPC_TCP}$")
    update_s: float = Field(default=0.2, gt=0, le=5.0)  # how often the tags are read from the cell
    application_uri: str = Field(default="urn:wicket-cell", min_length=1)  # the certificate's URI SAN
    certificate_file: str | None = None  # PEM or DER, relative to cell.yaml; given: the endpoint is secured
    private_key_file: str | None = None  # PEM, relative to cell.yaml
    user: str | None = Field(default=None, min_length=1)  # the one user a secured endpoint lets in
    password_file: str | None = None  # the user's password: the file's text, its last newline dropped

    @field_validator("endpoint")
    @classmethod
    def _port_in_range(cls, endpoint: str) -> str:
        if opc_tcp_address(endpoint)[1] > 65535:
            raise ValueError(f"the port of {endpoint!r} is beyond 65535")
        return endpoint

    @property
    def host(self) -> str:
        return opc_tcp_address(self.endpoint)[0]

    @property
    def secured(self) -> bool:
        return self.certificate_file is not None


def opc_tcp_address(endpoint: str) -> tuple[str, int]:
    """The host (without an IPv6 address's brackets) and port of an opc.tcp:// endpoint."""
    match = re.fullmatch(OPC_TCP, endpoint)
    if match is None:
        raise ValueError(f"expected opc.tcp://HOST:PORT, got {endpoint!r}")
    return match.group(1).strip("[]"), int(match.group(2))


def is_loopback(host: str) -> bool:
    """Whether only this machine can reach `host`: localhost, 127.0.0.0/8, ::1."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a name other than localhost may resolve anywhere
        return False


class Daemon(_Strict):
    """`wicket-cell run`: where it keeps its state, where it answers for its status."""

    state_dir: str = "/var/lib/wicket-cell"  # journal.sqlite and failed-captures/ (relative to this file)
    http: str = Field(default="127.0.0.1:8470", pattern=f"^{HOST_PORT}$")  # HOST:PORT of health, status and metrics
    stop_timeout_s: float = Field(default=30.0, gt=0)  # SIGTERM: how long the motion in progress may take to stop
    retention: Retention = Retention()
    opcua: OpcUa = OpcUa()


class CellFile(_Strict):
    devices: Devices
    camera_file: str
    hand_eye_file: str
    recipes: str
    T_base_pallet: Matrix4
    pallet: PalletGeometry = PalletGeometry()
    T_base_place: Matrix4  # the gripping point's pose when the pins hang on the conveyor's holders
    holders: Holders = Holders()
    reference_marker: ReferenceMarker
    capture: Capture = Capture()
    gripper: Gripper
    speeds: Speeds = Speeds()
    tolerances: Tolerances = Tolerances()
    iterations: Iterations = Iterations()
    policies: Policies = Policies()
    straightening: Straightening = Straightening()
    teach: Teach | None = None  # none: `recipe teach` works from images only
    daemon: Daemon = Daemon()

    _rigid = field_validator("T_base_pallet", "T_base_place")(_rigid)


class HandEyeFile(_Strict):
    T_tool_camera: Matrix4  # the camera in the flange frame, mm

    _rigid = field_validator("T_tool_camera")(_rigid)


class CellConfig:
    """A loaded and checked cell.yaml, with its camera, hand-eye transform and recipes loaded too."""

    def __init__(
        self, path: Path, file: CellFile, camera: CameraModel, T_tool_camera: np.ndarray, recipes: RecipeBook
    ) -> None:
        self.path = path
        self.file = file
        self.camera = camera
        self.T_tool_camera = T_tool_camera
        self.recipes = recipes

    @property
    def recipes_folder(self) -> Path:
        """The folder of the recipes the cell works by, where a taught recipe goes into production."""
        return (self.path.parent / self.file.recipes).resolve()

    @property
    def T_base_pallet(self) -> np.ndarray:
        return np.asarray(self.file.T_base_pallet, dtype=float)

    @property
    def T_base_place(self) -> np.ndarray:
        return np.asarray(self.file.T_base_place, dtype=float)

    @property
    def state_dir(self) -> Path:
        return (self.path.parent / self.file.daemon.state_dir).resolve()

    @property
    def overview_plan(self) -> ShotPlan:
        """The overview's shots over the pallet's inner area from the first capture distance, for the
        largest marker of the recipes (cell/shots.py)."""
        largest = max(r.marker.size_mm for r in self.recipes.recipes)
        return plan_overview(self.camera, self.file.capture.first_distance_mm, self.file.pallet.inner_mm, largest)


def _beside(path: Path, key: str, relative: str) -> Path:
    target = (path.parent / relative).resolve()
    if not target.exists():
        raise ConfigError(str(path), key, f"{relative!r} does not exist (looked for {target})")
    return target


def load_cell(path: str | Path) -> CellConfig:
    """Read, validate and complete a cell.yaml; every error names the file, the key and what was expected."""
    path = Path(path)
    try:
        file = CellFile.model_validate(read_yaml(path))
    except ValidationError as exc:
        raise validation_error(path, exc) from None
    camera = load_camera(_beside(path, "camera_file", file.camera_file))
    T_tool_camera = load_hand_eye(_beside(path, "hand_eye_file", file.hand_eye_file))
    recipes = load_recipes(_beside(path, "recipes", file.recipes))
    _opcua_secured(path, file.daemon.opcua)
    config = CellConfig(path, file, camera, T_tool_camera, recipes)
    _covered(config)
    return config


OPCUA_SECURITY_KEYS = ("certificate_file", "private_key_file", "user", "password_file")


def _opcua_secured(path: Path, opcua: OpcUa) -> None:
    """Refuses an OPC UA endpoint that anyone but this machine may reach without its security, and half
    of the security given: the certificate, its key, the user and the password file go together."""
    if not opcua.enabled:
        return
    given = {key: getattr(opcua, key) for key in OPCUA_SECURITY_KEYS}
    if not opcua.secured and is_loopback(opcua.host):
        stray = [key for key, value in given.items() if value is not None]
        if stray:
            raise ConfigError(
                str(path),
                f"daemon.opcua.{stray[0]}",
                "given without daemon.opcua.certificate_file: a secured endpoint needs "
                + ", ".join(OPCUA_SECURITY_KEYS),
            )
        return
    missing = [key for key, value in given.items() if value is None]
    if missing:
        why = (
            f"the endpoint {opcua.endpoint} is not on loopback, so it must be secured"
            if not is_loopback(opcua.host)
            else "a secured endpoint needs it"
        )
        raise ConfigError(
            str(path),
            f"daemon.opcua.{missing[0]}",
            f"required key is missing: {why} (Basic256Sha256 with the server's certificate and private key, "
            "a user and a password file; docs/daemon.md, PackML over OPC UA)",
        )
    for key in ("certificate_file", "private_key_file", "password_file"):
        _beside(path, f"daemon.opcua.{key}", given[key])


def _covered(config: CellConfig) -> None:
    """Refuses a first capture distance from which no number of overview shots leaves no gap: one shot
    sees no more than the overlap a marker needs between neighbours."""
    plan = config.overview_plan
    if not plan.covers:
        width, height = plan.size_mm
        raise ConfigError(
            str(config.path),
            "capture.first_distance_mm",
            f"from {config.file.capture.first_distance_mm:g} mm a shot of the camera ({config.file.camera_file}) "
            f"sees {width:.0f} x {height:.0f} mm, not more than the {plan.needed_mm:.0f} mm neighbouring "
            "shots must overlap by (the largest recipe's marker diagonal and the margin): no number of "
            "shots covers pallet.inner_mm without a gap; expected a larger distance",
        )


def save_hand_eye(T_tool_camera: np.ndarray, path: Path, how: str) -> None:
    """The hand-eye YAML `load_hand_eye` reads, with how it was found in its first line."""
    body = yaml.safe_dump(
        {"T_tool_camera": np.asarray(T_tool_camera, dtype=float).tolist()}, default_flow_style=None, sort_keys=False
    )
    path.write_text(f"# The camera in the flange frame (mm), {how}\n{body}", encoding="utf-8")


def load_hand_eye(path: Path) -> np.ndarray:
    """A hand-eye YAML (what `wicket-cell calibrate hand-eye` writes): T_tool_camera, checked rigid."""
    try:
        hand_eye = HandEyeFile.model_validate(read_yaml(path))
    except ValidationError as exc:
        raise validation_error(path, exc) from None
    return np.asarray(hand_eye.T_tool_camera, dtype=float)
