"""The twin's world rules: grips judged on the true pins, deliveries on the holders, touches, uncovered layers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from simulators.bench.scenes import with_pin_tilt
from simulators.cell.world import CellWorld
from simulators.scene.lenses import WIDE_OPTICS
from simulators.scene.render import Renderer
from simulators.scene.world import Chessboard, generate_pallet
from vision.camera_calibration import chessboard_corners
from vision.config import WIDE_CAMERA, load_camera
from vision.geometry import apply_transform, invert_transform, look_at, make_transform, unit


@pytest.fixture
def world(book) -> CellWorld:
    return CellWorld(generate_pallet(list(book.recipes), seed=7, layers=2))


def grip_pose(world: CellWorld, index: int, shift=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The tool pose that puts the fingers on this wicket's true gripping points, shifted in the tool frame."""
    wicket = next(w for w in world.pallet.wickets if w.index == index)
    g0, g1 = (p.grip_point for p in wicket.pins)
    x = unit(g0 - g1)
    z = unit(np.array([0.0, 0.0, -1.0]) + x[2] * x)
    pose = make_transform(np.column_stack([x, np.cross(z, x), z]), (g0 + g1) / 2)
    pose[:3, 3] += pose[:3, :3] @ np.asarray(shift)
    return pose


def test_both_pins_within_tolerance_lift_the_wicket_and_uncover_the_layer_below(world) -> None:
    top = world.visible.top_layer
    grip = world.close(grip_pose(world, 2))
    assert grip.held == (True, True) and grip.wicket == 2
    assert 2 not in [w.index for w in world.visible.wickets]
    assert world.held is not None and world.held.index == 2
    remaining_top = [w for w in world.visible.wickets if w.layer == top]
    assert len(remaining_top) == 3  # one taken from the four on top


def test_a_shift_beyond_the_capture_tolerance_loses_the_pin(world) -> None:
    inside = world.close(grip_pose(world, 2, shift=(0.0, 4.0, 0.0)))
    assert inside.held == (True, True)
    world.open(grip_pose(world, 2, shift=(0.0, 4.0, 0.0)))  # dropped back where it was taken
    outside = world.close(grip_pose(world, 2, shift=(0.0, 6.0, 0.0)))
    assert outside.held == (False, False) and outside.wicket is None


def test_a_pin_tilted_beyond_the_axis_tolerance_is_not_held(world) -> None:
    grip = world.close(grip_pose(world, 1))  # wicket 1 has a pin tilted 72 deg
    assert not all(grip.held) and grip.wicket is None
    assert max(a for a in grip.axis_errors_deg if a is not None) > world.layout.axis_tolerance_deg


def test_a_release_off_the_holders_is_a_drop_back_onto_the_pallet_or_beside_it(world) -> None:
    pose = grip_pose(world, 2)
    before = next(w for w in world.pallet.wickets if w.index == 2).pins[0].top_center.copy()
    world.close(pose)
    shifted = pose.copy()
    shifted[:3, 3] += [30.0, 0.0, 200.0]  # lifted and moved, then let go over the pallet
    record = world.open(shifted)
    assert record is not None and record["on_pallet"] and world.drops == [record] and world.deliveries == []
    landed = next(w for w in world.visible.wickets if w.index == 2).pins[0].top_center
    assert np.allclose(landed - before, [30.0, 0.0, 0.0], atol=1e-6)  # back on its layer, displaced
    world.close(grip_pose(world, 2))
    away = grip_pose(world, 2)
    away[:3, 3] = [565.0, -600.0, 600.0]  # over the robot's side of the cell
    assert world.open(away)["on_pallet"] is False
    assert 2 not in [w.index for w in world.visible.wickets]


def flange_at(world: CellWorld, tcp_mm) -> np.ndarray:
    """The flange pose (1 x 4 x 4) that puts the TCP at this point, tool pointing straight down."""
    T_pallet_tcp = make_transform(np.diag([1.0, -1.0, -1.0]), tcp_mm)
    return (T_pallet_tcp @ invert_transform(world.layout.T_flange_tcp))[None]


def test_the_tool_inside_a_wall_the_conveyor_or_a_wicket_stack_is_a_touch(world) -> None:
    assert world.touch(flange_at(world, [-10.0, 300.0, 100.0]))[1].endswith("touched the pallet wall (x = 0)")
    cx, cy, cz = world.layout.holder_center
    assert "touched the conveyor" in world.touch(flange_at(world, [cx, cy, cz - 100.0]))[1]
    assert world.touch(flange_at(world, [500.0, 300.0, 600.0])) is None  # high above everything
    middle = np.array([565.0, 365.0])
    top = min(
        (w for w in world.visible.wickets if w.layer == world.visible.top_layer),
        key=lambda w: float(np.linalg.norm(w.marker_center[:2] - middle)),
    )
    world.finger_spacing_mm = 120.0  # the fingers set for the smallest wicket type: clear of the walls
    over = top.marker_center - [0.0, 0.0, 40.0]  # the housing (down to 25 mm above the TCP) sinks into the stack
    assert world.touch(flange_at(world, over))[1].startswith("the gripper housing touched the wicket ")


def test_a_move_through_a_wall_is_a_touch_though_both_ends_are_clear(world) -> None:
    inside, outside = flange_at(world, [60.0, 300.0, 150.0]), flange_at(world, [-80.0, 300.0, 150.0])
    assert world.touch(inside) is None and world.touch(outside) is None
    shares = np.linspace(0.0, 1.0, 2)[:, None, None]
    ends = inside + shares * (outside - inside)  # the two cycles' poses alone: each clear of the wall ...
    assert world.touch(ends) is None
    swept = inside + np.linspace(0.0, 1.0, 40)[:, None, None] * (outside - inside)
    k, what = world.touch(swept)  # ... the sweep along the move finds the wall
    assert "pallet wall (x = 0)" in what and 0 < k < 39


def test_the_arm_itself_touches_a_wall(world) -> None:
    flange = flange_at(world, [500.0, 300.0, 700.0])
    arm = np.array([[[500.0, 300.0, 900.0], [-10.0, 300.0, 120.0], [-5.0, 300.0, 120.0], [0.0, 300.0, 120.0]]])
    assert world.touch(flange) is None
    assert world.touch(flange, arm)[1] == "the forearm touched the pallet wall (x = 0)"


def test_the_tool_in_a_zone_is_seen_there(world) -> None:
    cx, cy, cz = world.layout.holder_center

    def tool(tcp_mm):
        return world.tool_points(make_transform(np.diag([1.0, -1.0, -1.0]), tcp_mm))

    assert world.zones_occupied(tool([500.0, 300.0, 300.0])) == {"pallet"}
    assert world.zones_occupied(tool([500.0, 300.0, 460.0])) == set()  # transit height
    assert world.zones_occupied(tool([cx, cy, cz])) == {"conveyor"}


def hung_pose(world: CellWorld, index: int) -> np.ndarray:
    """The TCP pose, after a grip of this wicket, that hangs its pins' tops on the holders, long side out."""
    wicket = next(w for w in world.pallet.wickets if w.index == index)
    tops = np.array([p.top_center for p in wicket.pins])
    in_marker = apply_transform(invert_transform(wicket.T_pallet_marker), tops)
    rotation = np.diag([-1.0, -1.0, 1.0])  # the marker's y (the long side) points out, to -y
    T_marker = make_transform(rotation, np.asarray(world.layout.holder_center) - rotation @ in_marker.mean(axis=0))
    return T_marker @ invert_transform(world.T_tcp_wicket)


def gripped_for_the_holders(world: CellWorld, index: int = 2) -> np.ndarray:
    world.close(grip_pose(world, index))
    assert world.held is not None
    world.holder_spacing_mm = world.held.recipe.pin_spacing_mm
    return hung_pose(world, index)


def test_a_wicket_hung_on_the_holders_in_3d_is_delivered(world) -> None:
    record = world.open(gripped_for_the_holders(world))
    assert record in world.deliveries  # the pins' own spacing is off the recipe's by a few mm: within the hooks
    assert max(record["pin_errors_mm"]) < world.layout.holder_tolerance_mm
    assert max(abs(e) for e in record["height_errors_mm"]) < 1.0


def test_a_wicket_let_go_above_the_holders_drops(world) -> None:
    above = gripped_for_the_holders(world)
    above[2, 3] += 300.0  # right over the holders in x and y: the old judgement counted this delivered
    record = world.open(above)
    assert world.deliveries == [] and record in world.drops
    assert record["why"].startswith("a pin +300.") and record["why"].endswith("mm off its holder's height")


def test_the_holders_are_the_lines_not_the_wickets(world) -> None:
    pose = gripped_for_the_holders(world)
    world.holder_spacing_mm += 30.0  # the line set for another recipe
    record = world.open(pose)
    assert record in world.drops and record["why"].endswith("mm beside its holder")


def test_before_the_line_sets_its_holders_nothing_hangs(world) -> None:
    pose = gripped_for_the_holders(world)
    world.holder_spacing_mm = None  # the line never told its holders
    assert world.open(pose)["why"] == "the line had not set its holders"


def test_with_a_pitch_axis_the_fingers_stand_where_the_axis_is(world) -> None:
    wicket = next(w for w in world.pallet.wickets if w.index == 2)
    pins_apart = float(np.linalg.norm(wicket.pins[0].grip_point - wicket.pins[1].grip_point))
    axis = {"mm": pins_apart + 30.0}  # 15 mm outside each pin
    world.axis_spacing, world.axis_travel_mm = (lambda: axis["mm"]), (100.0, 700.0)
    assert world.close(grip_pose(world, 2)).held == (False, False)
    axis["mm"] = pins_apart
    assert world.close(grip_pose(world, 2)).held == (True, True)


def _held_by_the_axis(world: CellWorld) -> tuple:
    """Wicket 2 gripped by fingers a pitch axis set to its pins' spacing: the wicket, that spacing, the axis
    (its "mm" the spacing the test sets) and the grip pose."""
    wicket = next(w for w in world.pallet.wickets if w.index == 2)
    pins_apart = float(np.linalg.norm(wicket.pins[0].grip_point - wicket.pins[1].grip_point))
    axis = {"mm": pins_apart}
    world.axis_spacing, world.axis_travel_mm = (lambda: axis["mm"]), (100.0, 700.0)
    pose = grip_pose(world, 2)
    assert world.close(pose).held == (True, True)
    return wicket, pins_apart, axis, pose


def test_a_held_pin_spread_by_the_axis_turns_about_its_foot(world) -> None:
    wicket, pins_apart, axis, pose = _held_by_the_axis(world)
    still = world._held_pins(wicket, np.eye(4), pose)
    axis["mm"] = pins_apart + 20.0  # each finger 10 mm outward
    tops, axes = world._held_pins(wicket, np.eye(4), pose)
    x = pose[:3, 0]
    moved = [(tops[k] - still[0][k]) @ x for k in (0, 1)]
    # the tops swing outward, farther than the fingers (they stand farther from the foot)
    assert moved[0] > 10.0 and moved[1] < -10.0 and abs(moved[0] + moved[1]) < 3.0  # the pins stand unlike
    # and each pin leans outward about its foot by the push's angle, 10 mm over some 60-150 mm: 4-10 deg
    lean = [
        float(np.degrees(np.arctan2(axes[k] @ x, axes[k][2]) - np.arctan2(still[1][k] @ x, still[1][k][2])))
        for k in (0, 1)
    ]
    assert 3.0 < lean[0] < 12.0 and -12.0 < lean[1] < -3.0


def test_a_pallet_spec_picks_layers_and_recipes(book) -> None:
    from simulators.cell.cli import pallet_spec
    from vision.errors import ConfigError

    recipes = list(book.recipes)
    assert pallet_spec(None, recipes, 2) == (recipes, 2)
    assert pallet_spec("3", recipes, 2) == (recipes, 3)
    chosen, layers = pallet_spec(f"1:{recipes[0].name}", recipes, 2)
    assert layers == 1 and chosen == [recipes[0]]
    with pytest.raises(ConfigError, match="unknown recipe nope"):
        pallet_spec("2:nope", recipes, 2)
    with pytest.raises(ConfigError, match="LAYERS at least 1"):
        pallet_spec("0", recipes, 2)


def test_the_twin_says_which_wickets_a_gripper_pose_can_take(world) -> None:
    verdicts = {w.index: world.takeable(w) for w in world.visible.wickets}
    assert "" in verdicts.values()  # some can be taken ...
    assert any(v.startswith("no gripper pose within") for v in verdicts.values())  # ... some cannot, with the tolerance
    index = next(i for i, v in verdicts.items() if v == "")
    wicket = next(w for w in world.visible.wickets if w.index == index)
    tilted = with_pin_tilt(world.pallet, index, 0, 30.0, 1.0)
    assert CellWorld(tilted).takeable(next(w for w in tilted.wickets if w.index == index)).endswith("axis tolerance")
    near_wall = replace(
        wicket, pins=tuple(replace(p, top_center=p.top_center * [1.0, 0.0, 1.0] + [0.0, 5.0, 0.0]) for p in wicket.pins)
    )  # both pins 5 mm from the y = 0 wall
    assert world.takeable(near_wall) == "the tool would touch a wall, the conveyor or another wicket"


def test_a_wicket_under_another_is_not_takeable_until_that_one_is_gone(world) -> None:
    lower = [w for w in world.visible.wickets if w.layer == 0]
    verdicts = [world.takeable(w) for w in lower]
    assert all(v.startswith("under wicket ") for v in verdicts)
    covering = {int(v.split()[-1]) for v in verdicts}
    assert all(next(w for w in world.pallet.wickets if w.index == i).layer == 1 for i in covering)
    world.removed |= {w.index for w in world.pallet.wickets if w.layer == 1}
    assert not any(world.takeable(w).startswith("under") for w in lower)


def test_a_board_laid_in_the_cell_is_seen_where_it_lies(world) -> None:
    """The twin's camera shows a laid chessboard: its corners found where the board's frame projects them."""
    board = Chessboard((10, 7), 20.0)
    T_pallet_board = world.lay_board(board, [560.0, 370.0, 420.0], turn_deg=4.0)
    assert world.visible.boards[0].T_pallet_board is T_pallet_board
    camera = load_camera(WIDE_CAMERA)
    T_pallet_camera = look_at([580.0, 350.0, 720.0], [560.0, 370.0, 420.0])
    image = Renderer(camera, WIDE_OPTICS).render(world.visible, T_pallet_camera).image
    cols, rows = board.pattern
    xs, ys = np.meshgrid(np.arange(cols) * 20.0, np.arange(rows) * 20.0)
    grid = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    truth = camera.project(apply_transform(invert_transform(T_pallet_camera) @ T_pallet_board, grid))
    found = chessboard_corners(image, board.pattern, "the twin's view")
    assert np.sqrt(np.mean(np.sum((found - truth) ** 2, axis=1))) < 0.2  # px
    assert np.allclose(apply_transform(T_pallet_board, grid).mean(axis=0), [560.0, 370.0, 420.0])  # laid by its middle


def test_the_cells_release_plan_foresees_how_the_twins_held_pins_stand(world) -> None:
    """The cell plans the release (cell.release) from the pins as they stand, each turning about its foot a
    layer's height under the stack: given the twin's true pins, the twin's held pins, turned about their
    true feet to the planned spacing, stand as planned: each top across and in height from its hook, each
    pin's lean. The fingers move less than the tops must (the lever)."""
    from cell.config import Holders
    from cell.release import plan_hanging
    from cell.straighten import LeaningPin

    wicket, pins_apart, axis, pose = _held_by_the_axis(world)
    rotation, origin = pose[:3, :3], pose[:3, 3]
    up = rotation.T @ np.array([0.0, 0.0, 1.0])
    surface_z = float(wicket.T_pallet_marker[2, 3])
    pins = (
        LeaningPin(wicket.pins[0].grip_point, wicket.pins[0].axis, surface_z),
        LeaningPin(wicket.pins[1].grip_point, wicket.pins[1].axis, surface_z),
    )
    spec = wicket.recipe.pin
    tops_apart = abs(float((wicket.pins[0].top_center - wicket.pins[1].top_center) @ rotation[:, 0]))
    hooks_apart = tops_apart + 12.0  # each top must move 6 mm out
    plan = plan_hanging(
        pins,
        spec,
        world.pallet.layer_height_mm,
        pose,
        pins_apart,
        (100.0, 700.0),
        hooks_apart,
        up,
        Holders(),
    )
    assert plan.hangs and pins_apart < plan.spacing_mm < pins_apart + 12.0
    axis["mm"] = plan.spacing_mm
    tops, axes = world._held_pins(wicket, np.eye(4), pose)
    for k in (0, 1):
        top = rotation.T @ (tops[k] - origin)
        hook = np.sign(top[0]) * hooks_apart / 2 * np.array([1.0, 0.0, 0.0]) + spec.grip_offset_mm * up
        height = float((top - hook) @ up)
        beside = float(np.linalg.norm(top - hook - height * up))
        tilt = float(np.degrees(np.arccos(np.clip((rotation.T @ axes[k]) @ up, -1.0, 1.0))))
        assert beside == pytest.approx(plan.beside_mm[k], abs=0.3)
        assert height == pytest.approx(plan.height_mm[k], abs=0.3)
        assert tilt == pytest.approx(plan.tilts_deg[k], abs=0.2)
