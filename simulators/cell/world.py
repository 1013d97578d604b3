"""The cell's world for the digital twin: where things stand, and what a grip, a release or a touch does.

Everything is in the pallet frame (mm). The twin decides from the true pin geometry, never from
what the cell believes: a finger holds a pin only when the pin's gripping point lies within the
finger's capture tolerance in every tool axis and the pin's axis within the axis tolerance of the
closing direction; a wicket travels with the tool only with both pins held; it counts as delivered
only when both pins hang on the conveyor's holders, long side out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from simulators.scene.world import PALLET_INNER_MM, PALLET_WALL_MM, Chessboard, LaidBoard, Pallet, Sticker, Wicket
from vision.geometry import Array, apply_transform, invert_transform, make_transform, rot_z
from vision.grip import fit_grip


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the pallet frame, mm."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    def contains(self, point: Array) -> bool:
        return bool(np.all(np.asarray(point) >= self.low) and np.all(np.asarray(point) <= self.high))


@dataclass(frozen=True)
class CellLayout:
    """The twin's default cell (docs/simulator.md, CellLayout): a UR10e on a pedestal at the middle of the
    pallet's long side."""

    T_base_pallet: Array = field(
        default_factory=lambda: make_transform(np.eye(3), [-PALLET_INNER_MM[0] / 2, 300.0, -500.0])
    )
    T_flange_camera: Array = field(default_factory=lambda: make_transform(np.eye(3), [0.0, 90.0, 60.0]))
    T_flange_tcp: Array = field(default_factory=lambda: make_transform(np.eye(3), [0.0, 0.0, 180.0]))
    capture_tolerance_mm: float = 5.0  # per tool axis (thesis)
    axis_tolerance_deg: float = 10.0
    holder_center: tuple[float, float, float] = (PALLET_INNER_MM[0] / 2, -900.0, 450.0)  # conveyor holders' midpoint
    holder_tolerance_mm: float = 10.0
    long_side_tolerance_deg: float = 20.0
    light_output: int = 0  # standard digital output of the ring light
    wall_thickness_mm: float = 30.0
    approach_mm: float = 120.0  # the tool comes down its own axis this far onto the pins
    tool_clearance_mm: float = 20.0  # the fingers' and the flange's half width: nearer a wall than this, they touch it
    reference: Sticker = field(
        default_factory=lambda: Sticker(
            make_transform(np.eye(3), [-15.0, -15.0, PALLET_WALL_MM]), "DICT_4X4_250", 249, 60.0
        )
    )  # on a plate at a pallet corner

    def obstacles(self) -> dict[str, Box]:
        x, y = PALLET_INNER_MM
        t, h = self.wall_thickness_mm, PALLET_WALL_MM
        cx, cy, cz = self.holder_center
        return {
            "pallet wall (x = 0)": Box((-t, -t, 0.0), (0.0, y + t, h)),
            "pallet wall (x = max)": Box((x, -t, 0.0), (x + t, y + t, h)),
            "pallet wall (y = 0)": Box((-t, -t, 0.0), (x + t, 0.0, h)),
            "pallet wall (y = max)": Box((-t, y, 0.0), (x + t, y + t, h)),
            "conveyor": Box((cx - 400.0, cy - 150.0, 0.0), (cx + 400.0, cy + 150.0, cz - 60.0)),
        }


@dataclass
class Grip:
    """One closing of the gripper: what each finger found, with its true error in the tool frame."""

    wicket: int | None  # the wicket both fingers hold, or None
    held: tuple[bool, bool]
    errors_mm: tuple[list[float] | None, list[float] | None]  # tool-frame error to the nearest gripping point
    axis_errors_deg: tuple[float | None, float | None]


class CellWorld:
    def __init__(self, pallet: Pallet, layout: CellLayout | None = None) -> None:
        self.layout = layout or CellLayout()
        self.pallet = pallet
        self.removed: set[int] = set()
        self.foreign: list[Sticker] = []  # markers laid on the pallet that name no wicket type (a fault to inject)
        self.boards: list[LaidBoard] = []  # calibration boards laid in the cell
        self.held: Wicket | None = None
        self.T_tcp_wicket: Array | None = None
        self.grips: list[Grip] = []
        self.deliveries: list[dict] = []
        self.drops: list[dict] = []

    @property
    def visible(self) -> Pallet:
        """The pallet as it now stands (wickets taken off it are gone, uncovering the layer below), with the
        cell's reference marker and the calibration boards laid."""
        return replace(
            self.pallet.without(self.removed),
            stickers=(self.layout.reference, *self.foreign),
            boards=tuple(self.boards),
        )

    def lay_board(self, board: Chessboard, centre_mm: Array, turn_deg: float = 0.0) -> Array:
        """Lay a chessboard printed side up, its pattern's centre at `centre_mm` (on a stand: nothing else
        is in its way), turned about the vertical; its frame in the pallet frame."""
        rotation = rot_z(math.radians(turn_deg)) @ np.diag([1.0, -1.0, -1.0])
        T_pallet_board = make_transform(rotation, np.asarray(centre_mm, dtype=float) - rotation @ board.centre_mm)
        self.boards.append(LaidBoard(board, T_pallet_board))
        return T_pallet_board

    @staticmethod
    def fingers(T_pallet_tcp: Array, spacing_mm: float) -> Array:
        s = spacing_mm / 2
        return apply_transform(T_pallet_tcp, np.array([[s, 0.0, 0.0], [-s, 0.0, 0.0]]))

    def close(self, T_pallet_tcp: Array) -> Grip:
        """The fingers close at this TCP pose: which pins they hold, judged on the true geometry.

        The fingers are set to the spacing of the wicket type they close over (as the cell sets them
        from the recipe); finger 1 is at +x of the tool, finger 2 at -x.
        """
        rotation = T_pallet_tcp[:3, :3]
        closing = -rotation[:, 2]  # the tool's z points down the pins; a pin's axis points up
        best: tuple[float, Wicket, list[tuple[list[float], float]]] | None = None
        for wicket in self.visible.wickets:
            recipe = wicket.recipe
            fingers = self.fingers(T_pallet_tcp, recipe.finger_spacing_mm or recipe.pin_spacing_mm)
            per_finger = []
            for finger in fingers:
                pin = min(wicket.pins, key=lambda p: float(np.linalg.norm(p.grip_point - finger)))
                error = rotation.T @ (pin.grip_point - finger)
                axis_deg = math.degrees(math.acos(max(-1.0, min(1.0, float(pin.axis @ closing)))))
                per_finger.append((error.tolist(), axis_deg))
            worst = max(float(np.max(np.abs(e))) for e, _ in per_finger)
            if best is None or worst < best[0]:
                best = (worst, wicket, per_finger)
        if best is None:
            grip = Grip(None, (False, False), (None, None), (None, None))
        else:
            _, wicket, per_finger = best
            held = tuple(
                float(np.max(np.abs(e))) <= self.layout.capture_tolerance_mm and a <= self.layout.axis_tolerance_deg
                for e, a in per_finger
            )
            both = all(held)
            if both:
                self.held = wicket
                self.T_tcp_wicket = invert_transform(T_pallet_tcp) @ wicket.T_pallet_marker
                self.removed.add(wicket.index)
            grip = Grip(
                wicket.index if both else None,
                (bool(held[0]), bool(held[1])),
                (per_finger[0][0], per_finger[1][0]),
                (per_finger[0][1], per_finger[1][1]),
            )
        self.grips.append(grip)
        return grip

    def open(self, T_pallet_tcp: Array) -> dict | None:
        """The fingers open: a held wicket is delivered if it hangs on the holders, long side out, else dropped."""
        if self.held is None or self.T_tcp_wicket is None:
            return None
        wicket, self.held = self.held, None
        T_pallet_marker = T_pallet_tcp @ self.T_tcp_wicket
        self.T_tcp_wicket = None
        moved = T_pallet_marker @ invert_transform(wicket.T_pallet_marker)
        pins = [apply_transform(moved, pin.top_center) for pin in wicket.pins]
        holders = self.holders(wicket)
        pin_errors = min(
            (
                [float(np.linalg.norm(p[:2] - h[:2])) for p, h in zip(pins, order, strict=True)]
                for order in (holders, holders[::-1])
            ),
            key=max,
        )  # either pin may hang on either holder
        long_side = T_pallet_marker[:3, 1]  # the wicket's length runs along its marker's y
        out_deg = math.degrees(
            math.acos(max(-1.0, min(1.0, float(-long_side[1] / max(np.linalg.norm(long_side[:2]), 1e-9)))))
        )
        record = {"wicket": wicket.index, "pin_errors_mm": pin_errors, "long_side_out_error_deg": out_deg}
        if max(pin_errors) <= self.layout.holder_tolerance_mm and out_deg <= self.layout.long_side_tolerance_deg:
            self.deliveries.append(record)
        else:
            record["on_pallet"] = self._drop(wicket, T_pallet_marker)
            self.drops.append(record)
        return record

    def _drop(self, wicket: Wicket, T_pallet_marker: Array) -> bool:
        """A wicket let go away from the holders: over the pallet it lands on its layer where it was let
        go, displaced by the move; elsewhere it falls beside the cell and is gone."""
        x, y = T_pallet_marker[0, 3], T_pallet_marker[1, 3]
        if not (0.0 <= x <= self.pallet.inner_mm[0] and 0.0 <= y <= self.pallet.inner_mm[1]):
            return False
        landed = T_pallet_marker.copy()
        landed[2, 3] = wicket.T_pallet_marker[2, 3]
        moved = landed @ invert_transform(wicket.T_pallet_marker)
        plus, minus = (
            replace(pin, top_center=apply_transform(moved, pin.top_center), axis=moved[:3, :3] @ pin.axis)
            for pin in wicket.pins
        )
        dropped = replace(wicket, T_pallet_marker=landed, pins=(plus, minus))
        self.pallet = replace(
            self.pallet, wickets=tuple(dropped if w.index == wicket.index else w for w in self.pallet.wickets)
        )
        self.removed.discard(wicket.index)
        return True

    def takeable(self, wicket: Wicket) -> str:
        """Why no gripper pose takes this wicket's two pins at once ('' if one does), on the true pins.

        The pose is the fitted grip of the true gripping points and axes (vision.grip.fit_grip); it
        takes the wicket when each finger's error and axis misalignment are within the tolerances
        `close` judges, and the tool, at the grip or on its straight approach, turned either way
        round, touches nothing; and no wicket of a higher layer lies on it.
        """
        above = self.visible.lying_on(wicket)
        if above:
            return f"under wicket {above[0].index}"
        a, b = wicket.pins
        spacing = wicket.recipe.finger_spacing_mm or wicket.recipe.pin_spacing_mm
        fit = fit_grip(
            a.grip_point,
            a.axis,
            b.grip_point,
            b.axis,
            spacing,
            self.layout.capture_tolerance_mm,
            self.layout.axis_tolerance_deg,
        )
        if not fit.takes:
            return f"no gripper pose within the {fit.limit} tolerance"
        for turn in (np.eye(3), np.diag([-1.0, -1.0, 1.0])):
            T_pallet_tcp = make_transform(fit.grip.rotation @ turn, fit.grip.point_mm)
            path = [
                T_pallet_tcp @ make_transform(np.eye(3), [0.0, 0.0, -back])
                for back in np.linspace(0.0, self.layout.approach_mm, 7)
            ]
            if not any(self._near_wall(self.tool_points(T)) or self.collision(self.tool_points(T)) for T in path):
                return ""
        return "the tool would touch a wall or the conveyor"

    def _near_wall(self, points: Array) -> bool:
        """Whether a tool point below the wall tops (and the clearance) is within the clearance of a wall."""
        c, (x, y) = self.layout.tool_clearance_mm, self.pallet.inner_mm
        low = points[:, 2] < self.pallet.wall_height_mm + c
        inside = (points[:, 0] > c) & (points[:, 0] < x - c) & (points[:, 1] > c) & (points[:, 1] < y - c)
        return bool(np.any(low & ~inside))

    def tool_points(self, T_pallet_tcp: Array) -> Array:
        """The points of the tool that must stay clear of the walls: gripping point, flange, camera."""
        T_pallet_flange = T_pallet_tcp @ invert_transform(self.layout.T_flange_tcp)
        return np.array(
            [
                T_pallet_tcp[:3, 3],
                T_pallet_flange[:3, 3],
                apply_transform(T_pallet_flange, self.layout.T_flange_camera[:3, 3]),
            ]
        )

    def holders(self, wicket: Wicket) -> list[Array]:
        """Where the two pins of this wicket type must hang: the holders, the pin spacing apart along x."""
        half = wicket.recipe.pin_spacing_mm / 2
        centre = np.array(self.layout.holder_center)
        return [centre + [half, 0.0, 0.0], centre - [half, 0.0, 0.0]]

    def collision(self, points: Array) -> str:
        """The obstacle one of these tool points is inside, or ''."""
        for name, box in self.layout.obstacles().items():
            if any(box.contains(p) for p in points):
                return name
        return ""

    def truth(self) -> dict:
        return {
            "wickets": [
                {
                    "index": w.index,
                    "layer": w.layer,
                    "recipe": w.recipe.name,
                    "finger_spacing_mm": w.recipe.finger_spacing_mm or w.recipe.pin_spacing_mm,
                    "T_pallet_marker": w.T_pallet_marker.tolist(),
                    "not_takeable": self.takeable(w),
                    "pins": [
                        {
                            "top_center_mm": p.top_center.tolist(),
                            "grip_point_mm": p.grip_point.tolist(),
                            "axis": p.axis.tolist(),
                        }
                        for p in w.pins
                    ],
                }
                for w in self.visible.wickets
            ],
            "held": None if self.held is None else self.held.index,
            "grips": [g.__dict__ for g in self.grips],
            "deliveries": self.deliveries,
            "drops": self.drops,
            "boards": [
                {
                    "squares": list(b.board.squares),
                    "square_mm": b.board.square_mm,
                    "T_pallet_board": b.T_pallet_board.tolist(),
                }
                for b in self.boards
            ],
        }
