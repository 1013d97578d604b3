"""The cell's world for the digital twin: where things stand, and what a grip, a release or a touch does.

Everything is in the pallet frame (mm). The twin decides from the true pin geometry, never from
what the cell believes: a finger holds a pin only when the pin's gripping point lies within the
finger's capture tolerance in every tool axis and the pin's axis within the axis tolerance of the
closing direction; a wicket travels with the tool only with both pins held; it counts as delivered
only when both pins hang on the conveyor's holders, long side out.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from simulators.cell.shape import Box, Capsule, first_touch
from simulators.scene.world import PALLET_INNER_MM, PALLET_WALL_MM, Chessboard, LaidBoard, Pallet, Sticker, Wicket
from vision.geometry import Array, apply_transform, invert_transform, make_transform, rot_z
from vision.grip import fit_grip
from vision.recipes import Recipe


@dataclass(frozen=True)
class CellLayout:
    """The twin's default cell (docs/simulator.md, CellLayout): a UR10e on a pedestal at the middle of the
    pallet's long side."""

    T_base_pallet: Array = field(
        default_factory=lambda: make_transform(np.eye(3), [-PALLET_INNER_MM[0] / 2, 300.0, -500.0])
    )
    T_flange_camera: Array = field(default_factory=lambda: make_transform(np.eye(3), [0.0, 90.0, 60.0]))
    T_flange_tcp: Array = field(default_factory=lambda: make_transform(np.eye(3), [0.0, 0.0, 180.0]))
    # The cell's own frame (where its files put the pallet) in this pallet's frame: the conveyor, its holders,
    # the line's zones and the reference marker are fixed in the cell; a pallet the line stood off its place
    # is not (simulators/cell/commissioning.py).
    T_pallet_cell: Array = field(default_factory=lambda: np.eye(4))
    capture_tolerance_mm: float = 5.0  # per tool axis (thesis)
    axis_tolerance_deg: float = 10.0
    holder_center: tuple[float, float, float] = (PALLET_INNER_MM[0] / 2, -900.0, 450.0)  # conveyor holders' midpoint
    holder_tolerance_mm: float = 10.0  # a pin's top within this of its holder's hook, across (x, y) ...
    holder_height_tolerance_mm: float = 15.0  # ... and this in height: lower it jams, higher it falls off
    holder_axis_tolerance_deg: float = 15.0  # a pin tilted more than this from upright does not slide onto its hook
    long_side_tolerance_deg: float = 20.0
    light_output: int = 0  # standard digital output of the ring light
    wall_thickness_mm: float = 30.0
    approach_mm: float = 120.0  # the tool comes down its own axis this far onto the pins
    pallet_zone_above_walls_mm: float = (
        100.0  # the line's pallet zone: the pallet's footprint up to this over the walls
    )
    # the conveyor zone: its footprint up to this over the hooks (the pins' heads stand ~25 mm above them, the
    # fingers keep 25 mm more)
    conveyor_zone_above_holders_mm: float = 50.0
    # The tool's body in the flange frame (z toward the TCP, 180 mm down): housing, camera, fingers (at +-x, set
    # apart by the finger spacing); the arm's forearm and wrist by their radii (docs/simulator.md, "Tool shape").
    housing: Capsule = Capsule("gripper housing", (0.0, 0.0, 0.0), (0.0, 0.0, 110.0), 45.0)
    camera_body: Capsule = Capsule("camera", (0.0, 90.0, 0.0), (0.0, 90.0, 60.0), 28.0)
    finger_radius_mm: float = 9.0
    finger_root_mm: float = 110.0  # the fingers leave the housing this far below the flange
    forearm_radius_mm: float = 60.0
    wrist_radius_mm: float = 48.0
    reference: Sticker = field(
        default_factory=lambda: Sticker(
            make_transform(np.eye(3), [-15.0, -15.0, PALLET_WALL_MM]), "DICT_4X4_250", 249, 60.0
        )
    )  # on a plate at a pallet corner

    def in_pallet(self, cell_mm: tuple[float, float, float]) -> tuple[float, float, float]:
        """A point fixed in the cell, in this pallet's frame."""
        x, y, z = apply_transform(self.T_pallet_cell, np.asarray(cell_mm, dtype=float))
        return float(x), float(y), float(z)

    def _cell_box(self, low: tuple[float, float, float], high: tuple[float, float, float]) -> Box:
        """A box fixed in the cell, in this pallet's frame: moved with the pallet's displacement; its turn (a
        fraction of a degree) is left out, a millimetre or two at the far corners."""
        dx, dy, dz = self.in_pallet((0.0, 0.0, 0.0))
        return Box((low[0] + dx, low[1] + dy, low[2] + dz), (high[0] + dx, high[1] + dy, high[2] + dz))

    def obstacles(self) -> dict[str, Box]:
        x, y = PALLET_INNER_MM
        t, h = self.wall_thickness_mm, PALLET_WALL_MM
        cx, cy, cz = self.holder_center
        return {
            "pallet wall (x = 0)": Box((-t, -t, 0.0), (0.0, y + t, h)),
            "pallet wall (x = max)": Box((x, -t, 0.0), (x + t, y + t, h)),
            "pallet wall (y = 0)": Box((-t, -t, 0.0), (x + t, 0.0, h)),
            "pallet wall (y = max)": Box((-t, y, 0.0), (x + t, y + t, h)),
            "conveyor": self._cell_box((cx - 400.0, cy - 150.0, 0.0), (cx + 400.0, cy + 150.0, cz - 60.0)),
        }

    def zones(self) -> dict[str, Box]:
        """The line's safety zones, by the PLC's zone bit that says the robot is clear of each."""
        x, y = PALLET_INNER_MM
        t, h = self.wall_thickness_mm, PALLET_WALL_MM
        cx, cy, cz = self.holder_center
        return {
            "pallet": self._cell_box((-t, -t, -1e4), (x + t, y + t, h + self.pallet_zone_above_walls_mm)),
            "conveyor": self._cell_box(
                (cx - 400.0, cy - 150.0, -1e4), (cx + 400.0, cy + 150.0, cz + self.conveyor_zone_above_holders_mm)
            ),
        }


@dataclass
class Grip:
    """One closing of the gripper: what each finger found, with its true error in the tool frame."""

    wicket: int | None  # the wicket both fingers hold, or None
    held: tuple[bool, bool]
    errors_mm: tuple[list[float] | None, list[float] | None]  # tool-frame error to the nearest gripping point
    axis_errors_deg: tuple[float | None, float | None]
    tcp_mm: list[float] | None = None  # where the fingers closed
    marker_mm: list[float] | None = None  # the held wicket's true marker centre: which wicket the cell took


class CellWorld:
    def __init__(self, pallet: Pallet, layout: CellLayout | None = None) -> None:
        self.layout = layout or CellLayout()
        self.pallet = pallet
        self.pallet_number = 1  # the pallets the line has stood in the cell, this one included
        self.removed: set[int] = set()
        self.foreign: list[Sticker] = []  # markers laid on the pallet that name no wicket type (a fault to inject)
        self.boards: list[LaidBoard] = []  # calibration boards laid in the cell
        self.held: Wicket | None = None
        self.T_tcp_wicket: Array | None = None
        self.grips: list[Grip] = []
        self.deliveries: list[dict] = []
        self.drops: list[dict] = []
        # Fixed fingers are set for the wicket type on top of the pallet, then for the type they last closed
        # over (a gripper set up per type at changeover). A gripper with a pitch axis has its fingers where
        # the axis truly stands: `axis_spacing` (the drive's true spacing), set by the twin that has one.
        top = max(pallet.wickets, key=lambda w: w.layer).recipe
        self.finger_spacing_mm = top.type_spacing_mm
        self.axis_spacing: Callable[[], float] | None = None
        self.axis_travel_mm: tuple[float, float] | None = None
        self._held_by: tuple[int, int] = (0, 1)  # which pin of the held wicket is in finger 1, in finger 2
        self._held_spacing_mm = 0.0  # the fingers' spacing when they closed on it
        self.holder_spacing_mm: float | None = None  # what the line set its holders to (the PLC's word), if it has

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

    def spacing_for(self, recipe: Recipe) -> float:
        """Where the fingers stand when they close over a wicket of this type."""
        if self.axis_spacing is not None:
            return self.axis_spacing()
        return recipe.type_spacing_mm

    def spacing_now(self) -> float:
        return self.axis_spacing() if self.axis_spacing is not None else self.finger_spacing_mm

    @staticmethod
    def fingers(T_pallet_tcp: Array, spacing_mm: float) -> Array:
        s = spacing_mm / 2
        return apply_transform(T_pallet_tcp, np.array([[s, 0.0, 0.0], [-s, 0.0, 0.0]]))

    def close(self, T_pallet_tcp: Array) -> Grip:
        """The fingers close at this TCP pose: which pins they hold, judged on the true geometry.

        The fingers stand at the spacing `spacing_for` says (fixed fingers: the type's; a pitch axis: where
        it truly is); finger 1 is at +x of the tool, finger 2 at -x.
        """
        rotation = T_pallet_tcp[:3, :3]
        closing = -rotation[:, 2]  # the tool's z points down the pins; a pin's axis points up
        best: tuple[float, Wicket, list[tuple[list[float], float]], list[int], float] | None = None
        for wicket in self.visible.wickets:
            spacing = self.spacing_for(wicket.recipe)
            per_finger, taken = [], []
            for finger in self.fingers(T_pallet_tcp, spacing):
                k = min((0, 1), key=lambda i: float(np.linalg.norm(wicket.pins[i].grip_point - finger)))
                pin = wicket.pins[k]
                error = rotation.T @ (pin.grip_point - finger)
                axis_deg = math.degrees(math.acos(max(-1.0, min(1.0, float(pin.axis @ closing)))))
                per_finger.append((error.tolist(), axis_deg))
                taken.append(k)
            worst = max(float(np.max(np.abs(e))) for e, _ in per_finger)
            if best is None or worst < best[0]:
                best = (worst, wicket, per_finger, taken, spacing)
        if best is None:
            grip = Grip(None, (False, False), (None, None), (None, None), T_pallet_tcp[:3, 3].tolist())
        else:
            _, wicket, per_finger, taken, spacing = best
            self.finger_spacing_mm = spacing
            held = tuple(
                float(np.max(np.abs(e))) <= self.layout.capture_tolerance_mm and a <= self.layout.axis_tolerance_deg
                for e, a in per_finger
            )
            both = all(held)
            if both:
                self.held = wicket
                self.T_tcp_wicket = invert_transform(T_pallet_tcp) @ wicket.T_pallet_marker
                self.removed.add(wicket.index)
                self._held_by, self._held_spacing_mm = (taken[0], taken[1]), spacing
            grip = Grip(
                wicket.index if both else None,
                (bool(held[0]), bool(held[1])),
                (per_finger[0][0], per_finger[1][0]),
                (per_finger[0][1], per_finger[1][1]),
                T_pallet_tcp[:3, 3].tolist(),
                wicket.marker_center.tolist() if both else None,
            )
        self.grips.append(grip)
        return grip

    def open(self, T_pallet_tcp: Array) -> dict | None:
        """The fingers open: a held wicket is delivered if both pins hang on the holders (each pin's top within
        the holders' capture across and in height, its axis near upright), long side out; else it drops."""
        if self.held is None or self.T_tcp_wicket is None:
            return None
        wicket, self.held = self.held, None
        T_pallet_marker = T_pallet_tcp @ self.T_tcp_wicket
        self.T_tcp_wicket = None
        moved = T_pallet_marker @ invert_transform(wicket.T_pallet_marker)
        tops, axes = self._held_pins(wicket, moved, T_pallet_tcp)
        pins = list(tops)
        tilts = [math.degrees(math.acos(max(-1.0, min(1.0, float(axis[2]))))) for axis in axes]
        record: dict = {
            "pallet": self.pallet_number,
            "wicket": wicket.index,
            "pin_tilts_deg": tilts,
            "finger_spacing_mm": self.spacing_now(),
        }
        holders = self.holders()
        if holders is None:
            record["why"] = "the line had not set its holders"
        else:
            pin_errors, height_errors = min(
                (
                    (
                        [float(np.linalg.norm(p[:2] - h[:2])) for p, h in zip(pins, order, strict=True)],
                        [float(p[2] - h[2]) for p, h in zip(pins, order, strict=True)],
                    )
                    for order in (holders, holders[::-1])
                ),
                key=lambda errors: max(errors[0]),
            )  # either pin may hang on either holder
            record |= {"pin_errors_mm": pin_errors, "height_errors_mm": height_errors}
            layout = self.layout
            if max(pin_errors) > layout.holder_tolerance_mm:
                record["why"] = f"a pin {max(pin_errors):.1f} mm beside its holder"
            elif max(abs(e) for e in height_errors) > layout.holder_height_tolerance_mm:
                record["why"] = f"a pin {max(height_errors, key=abs):+.1f} mm off its holder's height"
            elif max(tilts) > layout.holder_axis_tolerance_deg:
                record["why"] = f"a pin tilted {max(tilts):.1f} deg from upright"
        # The bags hang from their holes on the pins: the wicket's length runs square to the line between
        # its pins (its marker's y, unless a finger has pushed a pin since, dragging the holes with it).
        across = np.cross([0.0, 0.0, 1.0], np.subtract(tops[0], tops[1]))
        long_side = across if float(across @ T_pallet_marker[:3, 1]) >= 0.0 else -across
        out_deg = math.degrees(
            math.acos(max(-1.0, min(1.0, float(-long_side[1] / max(np.linalg.norm(long_side[:2]), 1e-9)))))
        )
        record["long_side_out_error_deg"] = out_deg
        if "why" not in record and out_deg > self.layout.long_side_tolerance_deg:
            record["why"] = f"long side {out_deg:.0f} deg from out"
        if "why" not in record:
            self.deliveries.append(record)
        else:
            record["on_pallet"] = self._drop(wicket, T_pallet_marker)
            self.drops.append(record)
        return record

    def _held_pins(self, wicket: Wicket, moved: Array, T_pallet_tcp: Array) -> tuple[Array, Array]:
        """The held pins' tops and axes (pallet frame) as the tool carries them. Where a pitch axis changed
        the spacing since the fingers closed, each finger has pushed its pin's gripping point along the
        tool's x, and the pin, stiff, turns about its foot in the wicket's base plate under the stack of
        bags, a layer's height below the stack's surface (docs/simulator.md, "Pitch axis"): its top swings
        with the gripping point."""
        rotation = moved[:3, :3]
        tops = np.array([apply_transform(moved, p.top_center) for p in wicket.pins])
        axes = np.array([rotation @ p.axis for p in wicket.pins])
        change = self.spacing_now() - self._held_spacing_mm if self.axis_spacing is not None else 0.0
        if abs(change) < 1e-6:
            return tops, axes
        for finger, sign in zip(self._held_by, (1.0, -1.0), strict=True):
            pin = wicket.pins[finger]
            reach = wicket.pin_reach_mm(pin, self.pallet.layer_height_mm)  # as the pin stood in the stack
            foot = tops[finger] - reach * axes[finger]
            grip = tops[finger] - pin.grip_offset_mm * axes[finger] + sign * change / 2 * T_pallet_tcp[:3, 0]
            axes[finger] = (grip - foot) / np.linalg.norm(grip - foot)
            tops[finger] = foot + reach * axes[finger]
        return tops, axes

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
        fit = fit_grip(
            a.grip_point,
            a.axis,
            b.grip_point,
            b.axis,
            self.axis_travel_mm or wicket.recipe.type_spacing_mm,
            self.layout.capture_tolerance_mm,
            self.layout.axis_tolerance_deg,
        )
        if not fit.takes:
            return f"no gripper pose within the {fit.limit} tolerance"
        for turn in (np.eye(3), np.diag([-1.0, -1.0, 1.0])):
            T_pallet_tcp = make_transform(fit.grip.rotation @ turn, fit.grip.point_mm)
            path = [
                T_pallet_tcp @ make_transform(np.eye(3), [0.0, 0.0, -back])
                for back in np.linspace(0.0, self.layout.approach_mm, 25)
            ]
            flanges = np.array([T @ invert_transform(self.layout.T_flange_tcp) for T in path])
            if self._touch_without(flanges, wicket, fit.finger_spacing_mm) is None:
                return ""
        return "the tool would touch a wall, the conveyor or another wicket"

    def bodies(
        self, T_pallet_flanges: Array, arm_joints_mm: Array | None = None, finger_spacing_mm: float | None = None
    ) -> dict:
        """The tool's capsules (and the forearm's and wrist's, given the arm's joint origins: elbow, wrist 1,
        wrist 2, wrist 3, k x 4 x 3) at k flange poses (k x 4 x 4): part -> (ends a, b, radius, near wickets)."""
        layout = self.layout

        def placed(a: tuple, b: tuple) -> tuple[Array, Array]:
            ends = np.array([[*a, 1.0], [*b, 1.0]])
            points = T_pallet_flanges @ ends.T  # k x 4 x 2
            return points[:, :3, 0], points[:, :3, 1]

        tcp_z = float(layout.T_flange_tcp[2, 3])
        half = (finger_spacing_mm or self.spacing_now()) / 2
        parts = {c.name: (*placed(c.a, c.b), c.radius_mm, True) for c in (layout.housing, layout.camera_body)}
        for sign, name in ((1.0, "finger 1"), (-1.0, "finger 2")):
            parts[name] = (
                *placed((sign * half, 0.0, layout.finger_root_mm), (sign * half, 0.0, tcp_z)),
                layout.finger_radius_mm,
                False,
            )
        if arm_joints_mm is not None:
            parts["forearm"] = (arm_joints_mm[:, 0], arm_joints_mm[:, 1], layout.forearm_radius_mm, True)
            parts["wrist"] = (arm_joints_mm[:, 1], arm_joints_mm[:, 3], layout.wrist_radius_mm, True)
        return parts

    def touch(self, T_pallet_flanges: Array, arm_joints_mm: Array | None = None) -> tuple[int, str] | None:
        """The first of these k poses at which the tool (or the arm) touches a wall, the conveyor or a wicket
        stack on the pallet, and what touched what; None when all are clear. The stack under the gripping
        point at the last pose is the one the tool works on: it comes down onto its pins by design (and a
        tilted stack's box stands higher than its surface), so it is left out; its neighbours are not."""
        tcp = (T_pallet_flanges[-1] @ self.layout.T_flange_tcp)[:3, 3]
        stacks = {
            name: box
            for name, box in self.stacks().items()
            if not (box.low[0] <= tcp[0] <= box.high[0] and box.low[1] <= tcp[1] <= box.high[1])
        }
        found = first_touch(self.bodies(T_pallet_flanges, arm_joints_mm), self.layout.obstacles(), stacks)
        return None if found is None else (found[0], f"the {found[1]} touched the {found[2]}")

    def stacks(self) -> dict[str, Box]:
        """The wickets on the pallet as boxes, each from its layer's floor to its surface."""
        boxes = {}
        for w in self.visible.wickets:
            corners = w.footprint
            top = float(np.max(corners[:, 2]))
            (x0, y0), (x1, y1) = np.min(corners[:, :2], axis=0), np.max(corners[:, :2], axis=0)
            boxes[f"wicket {w.index}"] = Box(
                (float(x0), float(y0), top - self.pallet.layer_height_mm), (float(x1), float(y1), top)
            )
        return boxes

    def _touch_without(self, T_pallet_flanges: Array, wicket: Wicket, spacing_mm: float) -> tuple[int, str] | None:
        """`touch` with this wicket's own stack left out (the tool comes down onto it by design), the fingers
        at this spacing."""
        stacks = {k: v for k, v in self.stacks().items() if k != f"wicket {wicket.index}"}
        found = first_touch(
            self.bodies(T_pallet_flanges, finger_spacing_mm=spacing_mm), self.layout.obstacles(), stacks
        )
        return None if found is None else (found[0], f"the {found[1]} touched the {found[2]}")

    def tool_points(self, T_pallet_tcp: Array) -> Array:
        """The tool's points the zones are judged by: the gripping point, the flange, the camera."""
        return self.tool_points_along(T_pallet_tcp[None] @ invert_transform(self.layout.T_flange_tcp))[0]

    def tool_points_along(self, T_pallet_flanges: Array) -> Array:
        """`tool_points` at k flange poses (k x 4 x 4): k x 3 x 3."""
        offsets = np.array(
            [[*self.layout.T_flange_tcp[:3, 3], 1.0], [0.0, 0.0, 0.0, 1.0], [*self.layout.T_flange_camera[:3, 3], 1.0]]
        )
        return np.einsum("kij,pj->kpi", T_pallet_flanges, offsets)[:, :, :3]

    def zones_occupied(self, points: Array) -> set[str]:
        """The line's zones (pallet, conveyor) any of these tool points is in."""
        return {zone for zone, inside in self.zones_along(points[None]).items() if inside[0]}

    def zones_along(self, points: Array) -> dict[str, Array]:
        """For tool points at k poses (k x p x 3): per zone, whether any point of each pose is inside it."""
        return {
            name: np.all((points >= box.low) & (points <= box.high), axis=-1).any(axis=-1)
            for name, box in self.layout.zones().items()
        }

    def holders(self) -> list[Array] | None:
        """Where the two pins must hang: the holders, as far apart along x as the line set them; None before
        the line has set them."""
        if self.holder_spacing_mm is None:
            return None
        half = self.holder_spacing_mm / 2
        x, y, z = self.layout.holder_center
        return [np.array(self.layout.in_pallet((x + side * half, y, z))) for side in (1.0, -1.0)]

    def truth(self) -> dict:
        return {
            "wickets": [
                {
                    "index": w.index,
                    "layer": w.layer,
                    "recipe": w.recipe.name,
                    # where fixed fingers stand for it, or the pitch axis' travel
                    "finger_spacing_mm": self.axis_travel_mm or w.recipe.type_spacing_mm,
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
