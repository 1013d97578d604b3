"""A pin the overview predicted from its marker's frame (outside its shot), assigned in the cell's close-up
of the twin's scene: the rule of the overview, not the head nearest the prediction."""

from __future__ import annotations

from typing import cast

import numpy as np
import pytest

from cell.config import CellConfig, load_cell
from cell.overview import Found
from cell.pick import PickCycle
from drivers.camera import Camera
from simulators.bench import assignment
from simulators.bench.scenes import top_layer_wickets
from simulators.inprocess.robot import ModelRobot
from simulators.scene.lenses import WIDE_OPTICS
from simulators.scene.render import Renderer
from simulators.scene.world import Pallet, Wicket, generate_pallet
from simulators.ur.controller import Controller
from tests.sims import ROOT


@pytest.fixture(scope="module")
def config() -> CellConfig:
    return load_cell(ROOT / "config" / "cell-twin.yaml")


def _crowded(config: CellConfig) -> tuple[Pallet, Wicket]:
    """A wide wicket whose -a pin stands 14 to 15 mm off its spot, and a neighbour slid so that one of its
    pins stands nearer the spot than that own pin."""
    recipe = config.recipes.by_name("s6-xlarge")
    assert recipe is not None
    pallet = generate_pallet([recipe], seed=12, layers=1)
    target = top_layer_wickets(pallet)[0]
    rng = np.random.default_rng(5)
    pallet = assignment._off_the_spot(pallet, target, 1, rng)
    target = next(w for w in pallet.wickets if w.index == target.index)
    pallet, placed = assignment._neighbour_pallet(pallet, target, rng, assignment._nearer_than_own, 1)
    assert placed
    return pallet, next(w for w in pallet.wickets if w.index == target.index)


def _cycle_seeing(config: CellConfig, pallet: Pallet, monkeypatch: pytest.MonkeyPatch) -> PickCycle:
    """The cell's pick cycle whose close-ups are renders of `pallet` from the views it chooses (no move made)."""
    renderer = Renderer(config.camera, WIDE_OPTICS)
    cycle = PickCycle(config, ModelRobot(Controller("ur10e", 10.0)), cast(Camera, None))
    monkeypatch.setattr(cycle.station, "capture_from", lambda view: (renderer.render(pallet, view, seed=3).image, view))
    return cycle


def test_a_neighbours_head_nearer_the_predicted_spot_is_not_taken_for_the_own_pin(config, monkeypatch) -> None:
    """The head nearest the prediction is the neighbour's: the close-up's nearest-head rule takes it; the
    assignment of a predicted pin finds two candidates that fit, and leaves the wicket as ambiguous."""
    pallet, target = _crowded(config)
    spot = assignment._spot(target, 1)
    own = target.pins[1].top_center
    heads = [p.top_center for w in pallet.wickets for p in w.pins]
    nearest = min(heads, key=lambda top: float(np.linalg.norm((top - spot)[:2])))
    assert not np.allclose(nearest, own), "the scene has no foreign head nearer the spot"
    cycle = _cycle_seeing(config, pallet, monkeypatch)

    taken = cycle.measure_pin(spot, target.recipe, "nearest")  # as a pin the overview measured
    assert isinstance(taken, tuple)
    top = taken[0] + target.recipe.pin.grip_offset_mm * taken[1]
    assert np.linalg.norm(top - nearest) < 5.0 < np.linalg.norm(top - own)

    found = Found(
        target.recipe,
        target.marker_center,
        (target.pins[0].top_center, spot),
        "overview-1",
        target.T_pallet_marker,
        (False, True),
    )
    refused = cycle.measure_pin(spot, target.recipe, "predicted", found.prediction(1))
    assert isinstance(refused, str) and refused.startswith("ambiguous")
    why = cycle._measure(found, "wicket")
    assert isinstance(why, str) and why.startswith("a pin was not found at the second distance: ambiguous")
