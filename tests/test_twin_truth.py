"""The twin judges like the real world: commissioning errors the cell does not share, touches swept along
every controller cycle, zone bits checked against the arm, the line's holders set by the PLC."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.plc_interface import CELL_AREA, ZONE_CONVEYOR_CLEAR, ZONE_PALLET_CLEAR, CellWords, address, words
from drivers.ur_kinematics import MODELS
from simulators.cell import commissioning
from simulators.cell.coupling import Coupling
from simulators.cell.world import CellLayout, CellWorld
from simulators.inprocess.robot import ModelRobot
from simulators.plc.program import LineSettings, PlcProgram, holder_spacings
from simulators.scene.world import generate_pallet
from simulators.ur.control import DirectURControl
from simulators.ur.controller import Controller
from simulators.ur.servers import ControllerControl, Faults
from vision.config import NEW_TYPES, SHIPPED_RECIPES, WIDE_CAMERA, load_camera, load_recipes
from vision.geometry import apply_transform, invert_transform, make_transform


def rigid_error(T: np.ndarray) -> tuple[float, float]:
    angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1.0, 1.0)))
    return float(np.linalg.norm(T[:3, 3])), float(angle)


def test_each_seed_draws_a_commissioned_cell_of_the_documented_sizes() -> None:
    a, b = commissioning.drawn(5), commissioning.drawn(6)
    assert a.summary() == commissioning.drawn(5).summary()  # the same seed, the same cell
    assert a.summary() != b.summary()
    for errors in (a, b):
        mm, deg = rigid_error(errors.T_camera_error)
        assert 0 < mm < 5 * commissioning.HAND_EYE_SD_MM * 3**0.5 and 0 < deg < 5 * commissioning.HAND_EYE_SD_DEG * 3
        assert 0 < rigid_error(errors.T_tcp_error)[0] < 5 * commissioning.TCP_SD_MM * 3**0.5
        assert all(abs(f - 1) < 5 * commissioning.FOCAL_SD for f in errors.focal_scale) and errors.focal_scale != (1, 1)
    file = load_camera(WIDE_CAMERA)
    true = a.camera(file)
    assert not np.allclose(true.camera_matrix, file.camera_matrix) and true.image_size == file.image_size
    ideal = commissioning.ideal(5)
    assert np.array_equal(ideal.camera(file).camera_matrix, file.camera_matrix)
    assert np.array_equal(ideal.T_pallet_displacement(3), np.eye(4))


def test_each_new_pallet_stands_where_the_line_put_it() -> None:
    errors = commissioning.drawn(5)
    first, second = errors.T_pallet_displacement(1), errors.T_pallet_displacement(2)
    assert not np.allclose(first, second)
    for displacement in (first, second):
        mm, deg = rigid_error(displacement)
        assert 0 < deg <= commissioning.PALLET_YAW_DEG
        assert np.all(np.abs(displacement[:2, 3]) < commissioning.PALLET_SHIFT_MM + 4.0)  # the shift and the turn


@pytest.fixture
def arm():
    controller = Controller("ur10e", speedup=20.0)
    controller.start()
    robot = ModelRobot(controller)
    robot.connect()
    yield controller, robot
    controller.close()


def coupled(arm, book, errors: commissioning.Commissioning) -> tuple[Coupling, PlcProgram]:
    controller, _ = arm
    program = PlcProgram()
    recipes = list(book.recipes)
    world = CellWorld(generate_pallet([book.by_name("s1-mini")], seed=7, layers=1))  # fingers 120 mm apart
    ur = DirectURControl(ControllerControl(controller, Faults()).handle)
    return Coupling(world, recipes, 7, 1, MODELS["ur10e"], ur, program, errors), program


def test_the_twins_truth_is_off_the_cells_files_and_fixed_things_stay_fixed(arm, book) -> None:
    coupling, _ = coupled(arm, book, commissioning.drawn(7))
    files = CellLayout()
    truth = coupling.layout
    for true, filed in ((truth.T_flange_camera, files.T_flange_camera), (truth.T_flange_tcp, files.T_flange_tcp)):
        mm, deg = rigid_error(invert_transform(filed) @ true)
        assert 0 < mm < 3.0 and 0 < deg < 1.0
    assert not np.allclose(truth.T_base_pallet, files.T_base_pallet)
    reference_in_base = truth.T_base_pallet @ truth.reference.T_pallet_marker
    assert np.allclose(reference_in_base, files.T_base_pallet @ files.reference.T_pallet_marker)  # fixed in the cell
    holder = apply_transform(truth.T_base_pallet, np.array(truth.in_pallet(files.holder_center)))
    assert np.allclose(holder, apply_transform(files.T_base_pallet, np.array(files.holder_center)))
    ideal, _ = coupled(arm, book, commissioning.ideal(7))
    assert np.array_equal(ideal.layout.T_flange_camera, files.T_flange_camera)


def move_tcp(coupling: Coupling, robot: ModelRobot, tcp_mm: list[float]) -> None:
    """A straight line of the TCP (tool pointing down) to this point of the pallet frame."""
    T_pallet_tcp = make_transform(np.diag([1.0, -1.0, -1.0]), tcp_mm)
    T_base_flange = coupling.layout.T_base_pallet @ T_pallet_tcp @ invert_transform(coupling.layout.T_flange_tcp)
    robot.move_linear(T_base_flange, 750.0, 3000.0)


def sweep_all(coupling: Coupling, controller: Controller) -> None:
    """Coupling steps until every path sample of the arm so far is swept (a sweep takes a batch at most)."""
    for _ in range(1000):
        coupling.step()
        coupling.sweep_step()
        if coupling.path_seq >= controller.path[-1][0]:
            return
    raise AssertionError("the sweep did not catch up with the arm's path")


def tell_zones(program: PlcProgram, zones: int) -> None:
    """The cell's words as its PLC link writes them, with these zone bits."""
    program.written_by_cell(CELL_AREA, words(CellWords(zones=zones)))


def test_a_move_through_a_wall_between_two_steps_is_a_touch(arm, book) -> None:
    controller, robot = arm
    coupling, program = coupled(arm, book, commissioning.ideal(7))
    tell_zones(program, 0)  # in both zones, as the bits say: no lie
    for point in ([300.0, 300.0, 600.0], [300.0, 300.0, 150.0], [150.0, 300.0, 150.0]):
        move_tcp(coupling, robot, point)
    sweep_all(coupling, controller)
    assert coupling.collisions == [], "the way in is clear"
    move_tcp(coupling, robot, [-150.0, 300.0, 150.0])  # through the x = 0 wall, in one go between two steps
    assert coupling.world.touch(np.array([coupling._tcp(robot.joints().tolist())[0]])) is None  # clear at the end
    sweep_all(coupling, controller)
    assert len(coupling.collisions) == 1 and "touched the pallet wall (x = 0)" in coupling.collisions[0]
    assert coupling.zone_violations == []


def test_a_zone_bit_that_says_clear_while_the_tool_is_inside_is_a_violation(arm, book) -> None:
    controller, robot = arm
    coupling, program = coupled(arm, book, commissioning.drawn(7))
    tell_zones(program, ZONE_PALLET_CLEAR | ZONE_CONVEYOR_CLEAR)
    move_tcp(coupling, robot, [400.0, 300.0, 600.0])
    sweep_all(coupling, controller)
    assert coupling.zone_violations == []  # above the pallet zone
    move_tcp(coupling, robot, [400.0, 300.0, 300.0])  # in, the bit still saying clear: a lie
    sweep_all(coupling, controller)
    assert [v["zone"] for v in coupling.zone_violations] == ["pallet"]
    tell_zones(program, ZONE_CONVEYOR_CLEAR)  # told, now
    move_tcp(coupling, robot, [400.0, 300.0, 280.0])
    move_tcp(coupling, robot, [400.0, 300.0, 600.0])
    sweep_all(coupling, controller)
    assert len(coupling.zone_violations) == 1  # the tool inside only while the bit said so


def test_the_line_sets_its_holders_for_the_recipe_the_cell_brings() -> None:
    program = PlcProgram(LineSettings(changeover_s=1.0), holder_spacings={3: 240.0})
    start = 1000.0
    program.step(start)
    assert program.snapshot()["plc"]["holder_spacing_ds"] == 0
    tell_zones(program, ZONE_PALLET_CLEAR | ZONE_CONVEYOR_CLEAR)
    program.image[address("placing_recipe")] = 3
    program.step(start + 0.1)
    assert program.snapshot()["plc"]["conveyor_ready"] == 0  # the holders are moving
    program.step(start + 1.2)
    words_now = program.snapshot()["plc"]
    assert words_now["holder_spacing_ds"] == 2400 and words_now["conveyor_ready"] == 1
    program.image[address("placing_recipe")] = 9  # a recipe the line has no setting for
    program.step(start + 1.3)
    program.step(start + 2.5)
    assert "no holder setting for recipe 9" in program.snapshot()["alarms"]
    assert program.snapshot()["plc"]["holder_spacing_ds"] == 0


def test_a_reshoot_from_the_same_pose_is_another_exposure_with_noise_of_its_own(book) -> None:
    from simulators.camera.render_process import RenderProcess
    from simulators.scene.lenses import FIRST_DISTANCE_MM, WIDE_OPTICS
    from simulators.scene.render import Nuisances
    from simulators.scene.views import quadrant_views

    pallet = generate_pallet([book.by_name("s2-small")], seed=7, layers=1)
    renderer = RenderProcess(load_camera(WIDE_CAMERA), WIDE_OPTICS, Nuisances(), pallet)
    try:
        pose = quadrant_views(pallet, FIRST_DISTANCE_MM)[0]
        first, again = (renderer.render(pose, 1.0).astype(float) for _ in range(2))
    finally:
        renderer.close()
    assert not np.array_equal(first, again)  # fresh sensor noise ...
    assert abs(first.mean() - again.mean()) < 0.5 and np.mean(np.abs(first - again)) < 6.0  # ... on the same light
    assert len(renderer.spans) == 2 and all(end > start for start, end in renderer.spans)


def test_the_lines_holder_table_holds_the_twins_new_types_beside_the_shipped_ones() -> None:
    """A type none of the shipped recipes has is in the line's table as the plant adds it: else the holders
    would never be set for it and the cell would wait at the conveyor for ever (alarm 61)."""
    new = list(load_recipes(NEW_TYPES).recipes)
    table = holder_spacings(new)
    assert {r.number: r.pin_spacing_mm for r in new} == {101: 170.0, 102: 280.0}
    assert all(table[r.number] == r.pin_spacing_mm for r in [*new, *load_recipes(SHIPPED_RECIPES).recipes])
    assert 101 not in holder_spacings()
