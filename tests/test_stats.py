"""vision.stats against the thesis' Table 5.6 (test 5: the camera moved 20 mm in z between captures)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from vision.stats import describe, error_summary, step_deviation

X_P = [
    42.293,
    45.307,
    46.068,
    43.084,
    47.160,
    47.353,
    48.261,
    49.856,
    51.085,
    52.735,
    53.294,
    53.073,
    52.737,
    53.106,
    53.756,
    54.255,
    54.595,
    55.136,
]
Y_P = [
    68.666,
    73.184,
    73.919,
    70.384,
    75.133,
    75.682,
    76.448,
    77.162,
    77.935,
    78.669,
    79.221,
    79.759,
    80.283,
    80.922,
    81.448,
    82.063,
    82.709,
    83.203,
]
# The printed "Delta z_p" column. It does not match the differences of the printed z_p in every row
# (e.g. row 3: |-197.503 - -195.517| = 1.986, printed 41.986), so positions are rebuilt from it.
DELTA_Z_P = [
    41.242,
    23.413,
    41.986,
    45.723,
    20.338,
    23.593,
    26.612,
    24.512,
    25.812,
    20.806,
    22.578,
    22.698,
    20.029,
    20.935,
    20.472,
    20.175,
    20.468,
]
COMMANDED_DZ_MM = 20.0


def test_describe_x_p_matches_thesis() -> None:
    s = describe(X_P)
    assert s.count == 18
    assert s.mean == pytest.approx(50.175, abs=1e-3)
    assert s.sd == pytest.approx(4.1165, abs=1e-4)
    assert s.four_five_sigma == pytest.approx(18.5243, abs=1e-3)
    assert s.four_five_sigma == pytest.approx(4.5 * s.sd, rel=1e-12)
    assert s.max_abs == pytest.approx(50.175222 - 42.293, abs=1e-5)


def test_describe_y_p_matches_thesis() -> None:
    s = describe(Y_P)
    assert s.mean == pytest.approx(77.599, abs=1e-3)
    assert s.sd == pytest.approx(4.1672, abs=1e-4)
    assert s.four_five_sigma == pytest.approx(18.7524, abs=1e-3)


def test_step_deviation_matches_thesis_delta_z() -> None:
    positions = np.concatenate([[0.0], np.cumsum(DELTA_Z_P)])
    s = step_deviation(positions, COMMANDED_DZ_MM)
    np.testing.assert_allclose(s.steps, DELTA_Z_P, atol=1e-9)
    np.testing.assert_allclose(s.deviations, np.array(DELTA_Z_P) - COMMANDED_DZ_MM, atol=1e-9)
    assert s.mean_abs_deviation == pytest.approx(5.965, abs=1e-3)
    assert s.four_five_delta == pytest.approx(26.84, abs=1e-2)
    assert s.max_deviation == pytest.approx(25.723, abs=1e-9)


def test_step_deviation_ignores_direction_of_travel() -> None:
    s = step_deviation([100.0, 79.0, 60.0, 38.5], COMMANDED_DZ_MM)
    np.testing.assert_allclose(s.steps, [21.0, 19.0, 21.5])
    np.testing.assert_allclose(s.deviations, [1.0, 1.0, 1.5])
    assert s.mean_abs_deviation == pytest.approx(3.5 / 3)
    assert s.max_deviation == pytest.approx(1.5)


def test_step_results_are_read_only() -> None:
    s = step_deviation([0.0, 20.0, 41.0], COMMANDED_DZ_MM)
    with pytest.raises(ValueError, match="read-only"):
        s.deviations[0] = 0.0


@pytest.mark.parametrize("step", [0.0, -20.0, float("nan")])
def test_step_deviation_rejects_bad_commanded_step(step: float) -> None:
    with pytest.raises(ValueError, match="commanded_step must be a positive finite"):
        step_deviation([0.0, 20.0, 40.0], step)


def test_closed_form_sample_sd() -> None:
    s = describe([1.0, 2.0, 3.0, 4.0])
    assert s.count == 4
    assert s.mean == pytest.approx(2.5, abs=1e-12)
    assert s.sd == pytest.approx(1.2909944487, abs=1e-9)  # sqrt(5 / 3)
    assert s.max_abs == pytest.approx(1.5, abs=1e-12)


def test_error_summary_measures_worst_case_from_the_truth() -> None:
    e = error_summary([1.0, 2.0, 3.0, 4.0])
    assert e.count == 4
    assert e.mean == pytest.approx(2.5, abs=1e-12)
    assert e.sd == pytest.approx(1.2909944487, abs=1e-9)
    assert e.four_five_sigma == pytest.approx(4.5 * 1.2909944487, abs=1e-8)
    assert e.max_abs == pytest.approx(4.0, abs=1e-12)  # describe() would give 1.5 about the mean
    assert error_summary([-3.0, 1.0]).max_abs == pytest.approx(3.0, abs=1e-12)


CALLS: list[tuple[str, Callable[[list[float]], object]]] = [
    ("values", describe),
    ("measured_positions", lambda v: step_deviation(v, COMMANDED_DZ_MM)),
    ("errors", error_summary),
]


@pytest.mark.parametrize(("name", "call"), CALLS, ids=[name for name, _ in CALLS])
@pytest.mark.parametrize("values", [[5.0], []], ids=["one", "none"])
def test_fewer_than_two_values_rejected(name: str, call: Callable[[list[float]], object], values: list[float]) -> None:
    with pytest.raises(ValueError, match=f"{name} needs at least 2 values, got {len(values)}"):
        call(values)


@pytest.mark.parametrize(("name", "call"), CALLS, ids=[name for name, _ in CALLS])
def test_non_finite_values_rejected(name: str, call: Callable[[list[float]], object]) -> None:
    with pytest.raises(ValueError, match=f"{name} must be finite.*index 1"):
        call([1.0, float("nan"), 3.0])
