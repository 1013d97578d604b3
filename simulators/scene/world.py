"""World model of a pallet of wickets, with exact ground truth.

Pallet frame: origin at the inner corner of the pallet floor, x along the 1130 mm side, y along the
730 mm side, z up. Each wicket's marker frame (docs/recipes.md) lies in the wicket's top surface: x along
the pin line, y toward the bags, z out of the printed face (up); its pins stand near (+a, -b) and
(-a, -b), displaced by wrinkles and tilted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from vision.camera_calibration import Board
from vision.geometry import Array, apply_transform, make_transform, rot_z, tilt_matrix, unit
from vision.recipes import Recipe

PALLET_INNER_MM = (1130.0, 730.0)
PALLET_WALL_MM = 250.0  # wall height above the floor
HEADER_MARGIN_MM = 30.0  # from the pin line to the wicket's edge on the pin side
BAG_CLEARANCE_MM = 1.0  # of a head's lowest rim point over the bag surface


@dataclass(frozen=True)
class Pin:
    """One pin: the centre of its head's upper face and its axis (unit, from the shaft toward the top)."""

    top_center: Array  # pallet frame, mm
    axis: Array
    top_diameter_mm: float
    head_thickness_mm: float
    shaft_diameter_mm: float
    grip_offset_mm: float
    shaft_length_mm: float  # from the head's lower face to below the bag surface

    @property
    def grip_point(self) -> Array:
        return self.top_center - self.grip_offset_mm * self.axis

    @property
    def tilt_deg(self) -> float:
        return math.degrees(math.acos(max(-1.0, min(1.0, float(self.axis[2])))))


@dataclass(frozen=True)
class Wicket:
    index: int
    layer: int
    recipe: Recipe
    T_pallet_marker: Array = field(repr=False)
    pins: tuple[Pin, Pin] = field(repr=False)  # [the one near +a, the one near -a]

    @property
    def footprint_local(self) -> Array:
        """Corners of the top surface in the marker frame (4 x 3)."""
        w, length = self.recipe.wicket.width_mm, self.recipe.wicket.length_mm
        y0 = -self.recipe.pins.b_mm - HEADER_MARGIN_MM
        return np.array([[-w / 2, y0, 0.0], [w / 2, y0, 0.0], [w / 2, y0 + length, 0.0], [-w / 2, y0 + length, 0.0]])

    @property
    def footprint(self) -> Array:
        return apply_transform(self.T_pallet_marker, self.footprint_local)

    @property
    def marker_center(self) -> Array:
        return self.T_pallet_marker[:3, 3].copy()

    def pin_reach_mm(self, pin: Pin, layer_height_mm: float) -> float:
        """From the pin's top down its axis to the base plate it stands in, a layer's height under the
        stack's surface: the length a pushed pin turns about the end of (its foot)."""
        surface_z = float(self.T_pallet_marker[2, 3])
        return (float(pin.top_center[2]) - surface_z + layer_height_mm) / float(pin.axis[2])


@dataclass(frozen=True)
class Sticker:
    """A marker fixed in the cell, not on a wicket (the reference marker of the calibration check)."""

    T_pallet_marker: Array = field(repr=False)
    dictionary: str
    marker_id: int
    size_mm: float


@dataclass(frozen=True)
class Chessboard:
    """A printed calibration chessboard: `squares` (columns, rows) of `square_mm`, with a white margin; the
    board frame's origin is the first inner corner, x along the columns, y along the rows, z into the
    board (away from the camera)."""

    squares: tuple[int, int] = (10, 7)
    square_mm: float = 10.0
    margin_mm: float = 10.0

    def __post_init__(self) -> None:
        if len(self.squares) != 2 or min(self.squares) < 3 or not self.square_mm > 0 or self.margin_mm < 0:
            raise ValueError(
                f"a chessboard needs at least 3x3 squares of a positive size and a margin of 0 or more, got "
                f"{self.squares} squares of {self.square_mm:g} mm, margin {self.margin_mm:g} mm"
            )

    @property
    def pattern(self) -> tuple[int, int]:
        """Inner corners per row and per column: what cv2.findChessboardCorners is given."""
        return self.squares[0] - 1, self.squares[1] - 1

    @property
    def centre_mm(self) -> Array:
        """The middle of the pattern in the board frame, as the calibrations find it."""
        return Board("chessboard", self.squares, self.square_mm).centre_mm


@dataclass(frozen=True)
class LaidBoard:
    """A calibration chessboard laid in the cell, for the calibrations the robot drives."""

    board: Chessboard
    T_pallet_board: Array = field(repr=False)


@dataclass(frozen=True)
class Pallet:
    wickets: tuple[Wicket, ...]
    layer_height_mm: float
    seed: int
    inner_mm: tuple[float, float] = PALLET_INNER_MM
    wall_height_mm: float = PALLET_WALL_MM
    stickers: tuple[Sticker, ...] = ()
    boards: tuple[LaidBoard, ...] = ()

    def without(self, indices: set[int]) -> Pallet:
        """The pallet after the wickets with these indices were picked."""
        return replace(self, wickets=tuple(w for w in self.wickets if w.index not in indices))

    @property
    def top_layer(self) -> int:
        return max((w.layer for w in self.wickets), default=-1)

    def lying_on(self, wicket: Wicket) -> list[Wicket]:
        """The wickets of higher layers whose footprint overlaps this one's: it cannot be taken before them."""
        return [
            w for w in self.wickets if w.layer > wicket.layer and _overlap(w.footprint[:, :2], wicket.footprint[:, :2])
        ]


def _overlap(a: Array, b: Array) -> bool:
    """Whether two convex polygons (corners in order, N x 2) overlap: no edge normal of either separates them."""
    for polygon in (a, b):
        for edge in np.roll(polygon, -1, axis=0) - polygon:
            normal = np.array([-edge[1], edge[0]])
            pa, pb = a @ normal, b @ normal
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


@dataclass(frozen=True)
class Disturbance:
    """How transport and handling leave a pallet (all spreads are 1 sigma unless named max)."""

    shift_sd_mm: float = 8.0
    shift_max_mm: float = 20.0
    yaw_sd_deg: float = 4.0
    yaw_max_deg: float = 10.0
    surface_tilt_max_deg: float = 2.5
    height_sd_mm: float = 2.0
    pin_offset_max_mm: float = 15.0
    pin_height_sd_mm: float = 2.0
    tilt_sd_deg: float = 12.0  # the bulk of pins: |N(0, sd)| up to 30 deg ...
    tilt_tail_fraction: float = 0.1  # ... and a tail spread evenly from 30 to `tilt_max_deg`
    tilt_max_deg: float = 80.0
    gap_mm: float = 12.0  # nominal gap between neighbouring wickets


def sample_tilt_deg(rng: np.random.Generator, d: Disturbance) -> float:
    if rng.random() < d.tilt_tail_fraction:
        return float(rng.uniform(30.0, d.tilt_max_deg))
    return float(min(abs(rng.normal(0.0, d.tilt_sd_deg)), 30.0))


def clear_of_bag(recipe: Recipe, local_top: Array, local_axis: Array) -> Array:
    """The top (marker frame) raised where a tilted head would dip into the bag: a head rests on it."""
    spec = recipe.pin
    cos_tilt = float(local_axis[2]) / float(np.linalg.norm(local_axis))
    sin_tilt = math.sqrt(max(0.0, 1.0 - cos_tilt * cos_tilt))
    lowest = local_top[2] - spec.head_thickness_mm * cos_tilt - spec.top_diameter_mm / 2 * sin_tilt
    return local_top + np.array([0.0, 0.0, max(0.0, BAG_CLEARANCE_MM - lowest)])


def make_pin(recipe: Recipe, top_center: Array, axis: Array, surface_z_local: float = 0.0) -> Pin:
    """A pin of this recipe whose shaft reaches well below the bag surface."""
    spec = recipe.pin
    cos_tilt = max(float(axis[2]), 0.15)
    height = recipe.pins.height_mm + spec.head_thickness_mm
    return Pin(
        top_center=np.asarray(top_center, dtype=float),
        axis=unit(axis),
        top_diameter_mm=spec.top_diameter_mm,
        head_thickness_mm=spec.head_thickness_mm,
        shaft_diameter_mm=spec.shaft_diameter_mm,
        grip_offset_mm=spec.grip_offset_mm,
        shaft_length_mm=(height - surface_z_local) / cos_tilt + 20.0,
    )


def place_wicket(
    index: int, layer: int, recipe: Recipe, T_pallet_marker: Array, rng: np.random.Generator, d: Disturbance
) -> Wicket:
    """A wicket with its pins displaced by wrinkles and tilted in a random azimuth."""
    pins = []
    for side in (+1.0, -1.0):
        offset = rng.uniform(-1.0, 1.0, 2) * d.pin_offset_max_mm
        while np.hypot(*offset) > d.pin_offset_max_mm:
            offset = rng.uniform(-1.0, 1.0, 2) * d.pin_offset_max_mm
        local_top = np.array(
            [
                side * recipe.pins.a_mm + offset[0],
                -recipe.pins.b_mm + offset[1],
                recipe.pins.height_mm + rng.normal(0.0, d.pin_height_sd_mm),
            ]
        )
        tilt = math.radians(sample_tilt_deg(rng, d))
        local_axis = tilt_matrix(tilt, rng.uniform(0.0, 2.0 * math.pi)) @ np.array([0.0, 0.0, 1.0])
        local_top = clear_of_bag(recipe, local_top, local_axis)
        pins.append(make_pin(recipe, apply_transform(T_pallet_marker, local_top), T_pallet_marker[:3, :3] @ local_axis))
    return Wicket(index, layer, recipe, T_pallet_marker, (pins[0], pins[1]))


def _grid(recipe: Recipe, inner: tuple[float, float], gap: float) -> tuple[float, int, int]:
    """Base yaw (0 or 90 deg) and the columns and rows that fit most wickets of this recipe."""
    best = (0.0, 0, 0)
    for yaw in (0.0, math.pi / 2):
        along_x = recipe.wicket.width_mm if yaw == 0.0 else recipe.wicket.length_mm
        along_y = recipe.wicket.length_mm if yaw == 0.0 else recipe.wicket.width_mm
        nx = int((inner[0] + gap) // (along_x + gap))
        ny = int((inner[1] + gap) // (along_y + gap))
        if nx * ny > best[1] * best[2]:
            best = (yaw, nx, ny)
    return best


def generate_pallet(
    recipes: list[Recipe],
    seed: int,
    layers: int = 3,
    layer_height_mm: float = 80.0,
    disturbance: Disturbance | None = None,
) -> Pallet:
    """A pallet of `layers` layers, each of one recipe drawn from `recipes`, as transport leaves it."""
    d = disturbance or Disturbance()
    rng = np.random.default_rng(seed)
    wickets: list[Wicket] = []
    for layer in range(layers):
        recipe = recipes[int(rng.integers(len(recipes)))]
        yaw0, nx, ny = _grid(recipe, PALLET_INNER_MM, d.gap_mm)
        along_x = recipe.wicket.width_mm if yaw0 == 0.0 else recipe.wicket.length_mm
        along_y = recipe.wicket.length_mm if yaw0 == 0.0 else recipe.wicket.width_mm
        x_start = (PALLET_INNER_MM[0] - nx * along_x - (nx - 1) * d.gap_mm) / 2 + along_x / 2
        y_start = (PALLET_INNER_MM[1] - ny * along_y - (ny - 1) * d.gap_mm) / 2 + along_y / 2
        for ix in range(nx):
            for iy in range(ny):
                flip = math.pi if rng.random() < 0.5 else 0.0
                yaw = (
                    yaw0
                    + flip
                    + math.radians(float(np.clip(rng.normal(0, d.yaw_sd_deg), -d.yaw_max_deg, d.yaw_max_deg)))
                )
                shift = np.clip(rng.normal(0.0, d.shift_sd_mm, 2), -d.shift_max_mm, d.shift_max_mm)
                center = np.array([x_start + ix * (along_x + d.gap_mm), y_start + iy * (along_y + d.gap_mm)]) + shift
                z = (layer + 1) * layer_height_mm + rng.normal(0.0, d.height_sd_mm)
                surface_tilt = tilt_matrix(
                    math.radians(rng.uniform(0, d.surface_tilt_max_deg)), rng.uniform(0, 2 * math.pi)
                )
                rotation = surface_tilt @ rot_z(yaw)
                # The footprint's centre sits at the grid cell centre; the marker is off-centre toward the pins.
                footprint_center_local = np.array(
                    [0.0, -recipe.pins.b_mm - HEADER_MARGIN_MM + recipe.wicket.length_mm / 2, 0.0]
                )
                origin = np.array([center[0], center[1], z]) - rotation @ footprint_center_local
                wickets.append(place_wicket(len(wickets), layer, recipe, make_transform(rotation, origin), rng, d))
    return Pallet(tuple(wickets), layer_height_mm, seed)


# A wicket as an integrator lays one out to teach its type: no wrinkles, its pins upright at their spots.
STILL = Disturbance(pin_offset_max_mm=0.0, pin_height_sd_mm=0.0, tilt_sd_deg=0.0, tilt_tail_fraction=0.0)


def still_pallet(
    recipe: Recipe, yaw_deg: float, seed: int, disturbance: Disturbance = STILL, centre_x_mm: float | None = None
) -> Pallet:
    """One wicket of `recipe` on an empty pallet, its marker on the pallet's middle (or at `centre_x_mm`),
    one layer high, its surface tilted 1.5 deg: the pins stand at (+-a, -b, height) of its marker frame
    unless `disturbance` moves them."""
    x = PALLET_INNER_MM[0] / 2 if centre_x_mm is None else centre_x_mm
    pose = make_transform(
        tilt_matrix(math.radians(1.5), 0.7) @ rot_z(math.radians(yaw_deg)), [x, PALLET_INNER_MM[1] / 2, 80.0]
    )
    wicket = place_wicket(0, 0, recipe, pose, np.random.default_rng(seed), disturbance)
    return Pallet((wicket,), 80.0, seed)
