"""The release planned before the grip (cell/release.py): where the pitch axis sets the held pins, and
a wicket that no spacing hangs on the holders refused with the pin and the figure that would fail."""

from __future__ import annotations

import numpy as np
import pytest

from cell.config import Holders
from cell.release import plan_hanging
from cell.straighten import LeaningPin
from vision.geometry import make_transform, unit
from vision.recipes import PinSpec

SPEC = PinSpec()
PIVOT_MM = 80.0  # a layer's height
SURFACE_Z_MM = 60.0
DOWN_GRIP = make_transform(np.diag([1.0, -1.0, -1.0]), [500.0, 300.0, 75.0])
UP_IN_TOOL = np.array([0.0, 0.0, -1.0])  # the tool vertical at the release, its z down


def pins(half_apart_mm: float, outward: float) -> tuple[LeaningPin, LeaningPin]:
    """Pin A at +x and B at -x of the grip, their gripping points `half_apart_mm` from its middle, each
    leaning `outward` (the axis' x share) away from the other."""
    return (
        LeaningPin(np.array([500.0 + half_apart_mm, 300.0, 75.0]), unit([outward, 0.0, 1.0]), SURFACE_Z_MM),
        LeaningPin(np.array([500.0 - half_apart_mm, 300.0, 75.0]), unit([-outward, 0.0, 1.0]), SURFACE_Z_MM),
    )


def test_upright_pins_at_the_hooks_spacing_hang_as_they_were_gripped() -> None:
    plan = plan_hanging(pins(95.0, 0.0), SPEC, PIVOT_MM, DOWN_GRIP, 190.0, (100.0, 700.0), 190.0, UP_IN_TOOL, Holders())
    assert plan.hangs and plan.spacing_mm == pytest.approx(190.0, abs=0.5)
    assert max(plan.tilts_deg) < 0.5 and max(plan.beside_mm) < 0.5 and max(map(abs, plan.height_mm)) < 0.5


def test_pins_standing_wider_than_the_hooks_are_closed_by_less_than_their_tops_must_move() -> None:
    """Upright pins 200 mm apart, hooks at 190: the tops must come 5 mm in each; turning about their feet
    they get there with the fingers moving less, and lean a little."""
    plan = plan_hanging(
        pins(100.0, 0.0), SPEC, PIVOT_MM, DOWN_GRIP, 200.0, (100.0, 700.0), 190.0, UP_IN_TOOL, Holders()
    )
    assert plan.hangs and 190.0 < plan.spacing_mm < 200.0
    assert 0.5 < max(plan.tilts_deg) < 5.0


def test_pins_no_spacing_hangs_are_refused_with_the_pin_and_the_figure() -> None:
    """Gripped 134 mm apart, leaning 9 deg outward, the hooks 190 mm apart: spread to the hooks the pins
    would lean some 20 deg, kept where they are their tops stand 25 mm off the hooks."""
    plan = plan_hanging(
        pins(67.0, 0.16), SPEC, PIVOT_MM, DOWN_GRIP, 134.0, (100.0, 700.0), 190.0, UP_IN_TOOL, Holders()
    )
    assert not plan.hangs and plan.share > 1.0
    why = plan.why(Holders())
    assert why.startswith("it would not hang on the conveyor") and "pin " in why and "the holders take" in why


def test_fixed_fingers_release_at_the_grips_spacing() -> None:
    plan = plan_hanging(pins(97.0, 0.0), SPEC, PIVOT_MM, DOWN_GRIP, 194.0, None, 190.0, UP_IN_TOOL, Holders())
    assert plan.spacing_mm == 194.0 and plan.hangs
    assert plan.beside_mm == pytest.approx((2.0, 2.0), abs=0.01) and max(plan.tilts_deg) < 1e-6


def test_the_holders_margins_must_leave_something_to_take() -> None:
    with pytest.raises(ValueError, match="margins must be smaller"):
        Holders(max_tilt_deg=5.0, margin_deg=5.0)


def test_a_pin_that_would_lean_off_its_hook_is_one_a_push_upright_mends_a_top_beside_it_is_not() -> None:
    """Pin A leaning 14 deg across the pin line, at the hooks' spacing: no spacing stands it up (the axis
    moves the tops along the line), so it would hang too steep, its lean what fails. Upright pins 230 mm
    apart on fixed fingers fail beside their hooks instead: no push mends that."""
    a, b = pins(95.0, 0.0)
    lean = np.radians(14.0)
    leaning = (LeaningPin(a.grip_mm, np.array([0.0, np.sin(lean), np.cos(lean)]), SURFACE_Z_MM), b)
    plan = plan_hanging(leaning, SPEC, PIVOT_MM, DOWN_GRIP, 190.0, (100.0, 700.0), 190.0, UP_IN_TOOL, Holders())
    assert not plan.hangs and plan.leans_too_far(Holders()) and "pin A would lean" in plan.why(Holders())
    wide = plan_hanging(pins(115.0, 0.0), SPEC, PIVOT_MM, DOWN_GRIP, 230.0, None, 190.0, UP_IN_TOOL, Holders())
    assert not wide.hangs and not wide.leans_too_far(Holders()) and "beside its hook" in wide.why(Holders())
