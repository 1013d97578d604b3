"""A leaning pin pushed upright: the cell's plan of the push (cell/straighten.py) played through the twin's
model of how a pin answers a finger (simulators/cell/pushes.py), the finger's path in 0.25 mm steps."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cell.config import CellConfig, Straightening, load_cell
from cell.pick import LEANS_BIND
from cell.straighten import LeaningPin, PushPlan, plan_push
from simulators.cell.pushes import PinPushes, PinResponse
from simulators.scene.world import Pallet, Pin, Wicket, generate_pallet
from tests.sims import ROOT
from vision.geometry import apply_transform, axis_angle_matrix, make_transform, unit
from vision.grip import fit_grip

LAYER_MM, SPRINGBACK = 80.0, 0.25


@pytest.fixture(scope="module")
def config() -> CellConfig:
    config = load_cell(ROOT / "config" / "cell-twin.yaml")
    config.file = config.file.model_copy(update={"straightening": Straightening(enabled=True, springback=SPRINGBACK)})
    return config


def leaning(tilt_deg: float, azimuth_deg: float) -> tuple[Pallet, Wicket]:
    """A one-layer pallet whose first wicket's pin A is turned about its foot to lean this far, this way."""
    pallet = generate_pallet(
        [load_cell(ROOT / "config" / "cell-twin.yaml").recipes.by_name("s2-small")], seed=3, layers=1
    )
    wicket = pallet.wickets[0]
    pin = wicket.pins[0]
    surface_z = float(wicket.T_pallet_marker[2, 3])
    reach = (float(pin.top_center[2]) - surface_z + LAYER_MM) / float(pin.axis[2])
    foot = pin.top_center - reach * pin.axis
    way = np.radians(azimuth_deg)
    axis = axis_angle_matrix([-math.sin(way), math.cos(way), 0.0], math.radians(tilt_deg)) @ [0.0, 0.0, 1.0]
    turned = replace(pin, top_center=foot + reach * axis, axis=axis)
    wicket = replace(wicket, pins=(turned, wicket.pins[1]))
    return replace(pallet, wickets=(wicket, *pallet.wickets[1:])), wicket


def plan_for(config: CellConfig, wicket: Wicket, finger: int = 1) -> PushPlan | str:
    pin = wicket.pins[0]
    spacing = wicket.recipe.type_spacing_mm
    return plan_push(
        0,
        LeaningPin(pin.grip_point, pin.axis, float(wicket.T_pallet_marker[2, 3])),
        wicket.recipe.pin,
        spacing,
        config,
        finger,
    )


def play(config: CellConfig, pallet: Pallet, plan: PushPlan, response: PinResponse) -> tuple[Pallet, PinPushes]:
    """The fingers along the plan's path (down, the push, back, up), through the twin's pins."""
    g = config.file.gripper
    tcp_z = float(g.T_flange_tcp[2][3])
    spacing = pallet.wickets[0].recipe.type_spacing_mm
    pushes = PinPushes(response, (1, 1), LAYER_MM, g.capture_tolerance_mm, g.finger_radius_mm)
    path = list(plan.path)
    for a, b in zip(path, path[1:], strict=False):
        steps = max(2, int(np.linalg.norm(b[:3, 3] - a[:3, 3]) / 0.25))
        poses = [replace_translation(a, a[:3, 3] + t * (b[:3, 3] - a[:3, 3])) for t in np.linspace(0.0, 1.0, steps)]
        fingers = []
        for sign in (1.0, -1.0):
            offsets = np.array([[sign * spacing / 2, 0.0, g.finger_root_mm - tcp_z], [sign * spacing / 2, 0.0, 0.0]])
            ends = np.array([apply_transform(T, offsets) for T in poses])
            fingers.append((ends[:, 0], ends[:, 1]))
        pallet = pushes.sweep(pallet, set(), fingers) or pallet
    return pallet, pushes


def replace_translation(T: np.ndarray, t: np.ndarray) -> np.ndarray:
    moved = T.copy()
    moved[:3, 3] = t
    return moved


@pytest.mark.parametrize(
    ("tilt_deg", "azimuth_deg", "finger"), [(12.0, 0.0, 1), (20.0, 135.0, 2), (35.0, 250.0, 1), (28.0, 300.0, 2)]
)
def test_a_planned_push_leaves_the_pin_upright_once_it_has_sprung_back(config, tilt_deg, azimuth_deg, finger) -> None:
    pallet, wicket = leaning(tilt_deg, azimuth_deg)
    plan = plan_for(config, wicket, finger)
    assert isinstance(plan, PushPlan), plan
    after, pushes = play(config, pallet, plan, PinResponse(SPRINGBACK, 0.0, 0.0))
    pin = after.wickets[0].pins[0]
    assert [r["pin"] for r in pushes.record] == [0]
    assert pin.tilt_deg < 1.5, pushes.record
    assert np.linalg.norm(pin.top_center - plan.expected_top_mm) < 2.0  # where the close-up looks for it
    assert after.wickets[0].pins[1] is wicket.pins[1]  # the other pin untouched


def test_a_pin_that_takes_no_set_springs_all_the_way_back(config) -> None:
    pallet, wicket = leaning(20.0, 45.0)
    plan = plan_for(config, wicket)
    assert isinstance(plan, PushPlan)
    after, pushes = play(config, pallet, plan, PinResponse(SPRINGBACK, 0.0, 1.0))
    assert pushes.record[0]["no_set"] and abs(after.wickets[0].pins[0].tilt_deg - 20.0) < 0.5


def test_a_pin_too_steep_or_already_upright_is_not_pushed(config) -> None:
    assert "more than straightening.max_tilt_deg" in str(plan_for(config, leaning(65.0, 0.0)[1]))
    assert "nothing to push" in str(plan_for(config, leaning(1.0, 0.0)[1]))


def test_a_finger_that_takes_a_pin_into_its_jaw_does_not_push_it(config) -> None:
    """The grip's approach: a finger coming down the pin's own line is not a push."""
    pallet, wicket = leaning(15.0, 0.0)
    pin: Pin = wicket.pins[0]
    g = config.file.gripper
    tips = np.array([pin.grip_point + (60.0 - h) * unit(pin.axis) for h in np.linspace(0.0, 60.0, 200)])
    roots = tips + (g.T_flange_tcp[2][3] - g.finger_root_mm) * unit(pin.axis)
    pushes = PinPushes(PinResponse(), (1, 1), LAYER_MM, g.capture_tolerance_mm, g.finger_radius_mm)
    far = tips + [0.0, 500.0, 0.0]
    assert pushes.sweep(pallet, set(), [(roots, tips), (far + 70.0, far)]) is None and pushes.record == []


@pytest.mark.parametrize("friction", [PinResponse().friction, 0.0])
def test_a_push_planned_from_a_measurement_a_little_off_still_stands_the_pin_up_where_friction_holds(
    config, friction
) -> None:
    """The close-up's pin is off the truth by some 1.5 mm and 1 deg; a finger that holds the pin by friction
    carries it round all the same. Without friction (the contrast) a round finger rolls a round pin off."""
    pallet, wicket = leaning(32.0, 160.0)
    pin = wicket.pins[0]
    rng = np.random.default_rng(5)
    tilts = []
    for draw in range(6):
        turn = axis_angle_matrix(unit(rng.normal(size=3)), math.radians(rng.normal(0.0, 1.0)))
        measured = LeaningPin(
            pin.grip_point + rng.normal(0.0, 1.5, 3), turn @ pin.axis, float(wicket.T_pallet_marker[2, 3])
        )
        spacing = wicket.recipe.type_spacing_mm
        plan = plan_push(0, measured, wicket.recipe.pin, spacing, config, 1 + draw % 2)
        assert isinstance(plan, PushPlan), plan
        after, _ = play(config, pallet, plan, PinResponse(SPRINGBACK, 0.0, 0.0, friction))
        tilts.append(after.wickets[0].pins[0].tilt_deg)
    if friction:
        assert max(tilts) < 4.0, tilts
    else:
        assert min(tilts) > 4.0, tilts


def test_one_pin_leaning_from_the_other_may_bind_on_the_grips_height_and_a_push_frees_it_too() -> None:
    """A wide wicket, pin A leaning 13.9 deg along the pin line and its gripping point 4 mm low: the approach
    tilted toward it meets A and B at heights the fingers cannot both take (capture z binds, not the
    axis); upright, both are taken. The cell pushes for either."""
    lean = np.array([math.sin(math.radians(13.9)), 0.0, math.cos(math.radians(13.9))])
    up = np.array([0.0, 0.0, 1.0])
    leaning = fit_grip([202.75, 0.0, -4.0], lean, [-202.75, 0.0, 0.0], up, (100.0, 700.0), 3.0, 9.5)
    assert not leaning.takes and leaning.limit == "capture z" and leaning.limit in LEANS_BIND
    assert fit_grip([202.75, 0.0, -4.0], up, [-202.75, 0.0, 0.0], up, (100.0, 700.0), 3.0, 9.5).takes


@pytest.mark.parametrize(("steep_deg", "futile"), [(60.0, True), (8.0, False)])
def test_a_push_that_would_leave_the_pins_too_far_apart_for_one_grip_is_not_made(config, steep_deg, futile) -> None:
    """Pin A leans beyond what a push may take; pin B, 20 deg, may be pushed. With A at 60 deg, B upright
    would still lean too far from it for one grip: the push would cost its seconds and mend nothing, and
    the wicket is left at once, saying so. With A at 8 deg, B upright makes the pair grippable: it is pushed."""
    from cell.overview import Found
    from cell.pick import FUTILE_PUSH, PickCycle
    from simulators.inprocess.robot import ModelRobot
    from simulators.ur.controller import Controller

    cycle = PickCycle(config, ModelRobot(Controller("ur10e", 10.0)), None)  # no shot taken, no move made
    recipe = config.recipes.by_name("s2-small")
    assert recipe is not None
    surface = 75.0
    half = recipe.type_spacing_mm / 2
    a_axis = unit([math.sin(math.radians(steep_deg)), 0.0, math.cos(math.radians(steep_deg))])
    b_axis = unit([0.0, math.sin(math.radians(20.0)), math.cos(math.radians(20.0))])
    pins = (
        (np.array([565.0 + half, 365.0, surface + 10.0]), a_axis),
        (np.array([565.0 - half, 365.0, surface + 10.0]), b_axis),
    )
    marker = np.array([565.0, 365.0, surface])
    found = Found(recipe, marker, (pins[0][0], pins[1][0]), "overview-1", make_transform(np.eye(3), marker))
    measured = cycle._fitted(found, pins)
    assert not measured.fit.takes
    plan = cycle._push_plan(found, measured)
    if futile:
        assert isinstance(plan, str) and "pin A: the pin leans 60" in plan and f"pin B: {FUTILE_PUSH}" in plan
    else:
        assert not isinstance(plan, str) and plan.pin == 1
