"""Statistics of measurement tests, computed as the thesis analyses its tests (chapter 5).

The thesis states a measurement's accuracy as 4.5 sigma, the band of Six Sigma practice (six sigma less
the customary 1.5 sigma long-term shift). Three summaries cover three kinds of test:

- `describe`: repeated measurements of a thing whose true value is unknown (spread about their mean);
- `step_deviation`: positions measured while the camera moved by a known constant step (Table 5.6);
- `error_summary`: errors against a known truth (the simulator's ground truth), where bias counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from vision.geometry import Array

SIGMA_FACTOR = 4.5


@dataclass(frozen=True)
class Summary:
    """Mean, sample SD, 4.5 sigma and the worst case of a series of values."""

    count: int
    mean: float
    sd: float  # sample standard deviation (ddof=1)
    four_five_sigma: float
    max_abs: float  # largest |value - reference|: the mean for `describe`, zero for `error_summary`


@dataclass(frozen=True)
class StepSummary:
    """How far the measured steps between consecutive captures stray from the commanded step."""

    commanded_step: float
    steps: Array  # |p[i+1] - p[i]|, read-only
    deviations: Array  # |step - commanded_step|, read-only
    mean_abs_deviation: float
    four_five_delta: float  # 4.5 x mean_abs_deviation
    max_deviation: float


def describe(values: ArrayLike) -> Summary:
    """Mean, sample SD and 4.5 sigma of repeated measurements, as the thesis tabulates them."""
    v = _series(values, "values")
    return _summary(v, reference=float(v.mean()))


def step_deviation(measured_positions: ArrayLike, commanded_step: float) -> StepSummary:
    """Deviations of measured steps from a known constant step of the camera (thesis Table 5.6).

    Only differences of positions are compared, so the unknown offset between the camera and the
    measured frame cancels. As in the thesis, the band is 4.5 times the mean absolute deviation: the
    deviations are magnitudes, not errors of either sign about a mean.
    """
    positions = _series(measured_positions, "measured_positions")
    if not (math.isfinite(commanded_step) and commanded_step > 0):
        raise ValueError(f"commanded_step must be a positive finite step size, got {commanded_step!r}")
    steps = np.abs(np.diff(positions))
    deviations = np.abs(steps - commanded_step)
    steps.flags.writeable = False
    deviations.flags.writeable = False
    mean = float(deviations.mean())
    return StepSummary(float(commanded_step), steps, deviations, mean, SIGMA_FACTOR * mean, float(deviations.max()))


def error_summary(errors: ArrayLike) -> Summary:
    """Bias, sample SD, 4.5 sigma and worst case of errors against a known truth.

    Unlike `describe`, the worst case is measured from zero (the truth), not from the mean, so a
    systematic offset shows in it.
    """
    return _summary(_series(errors, "errors"), reference=0.0)


def _summary(v: Array, reference: float) -> Summary:
    sd = float(v.std(ddof=1))
    return Summary(len(v), float(v.mean()), sd, SIGMA_FACTOR * sd, float(np.abs(v - reference).max()))


def _series(values: ArrayLike, name: str) -> Array:
    """A 1-D float array of at least two finite values: a sample SD or a step needs two."""
    v = np.atleast_1d(np.asarray(values, dtype=float))
    if v.ndim != 1:
        raise ValueError(f"{name} must be a 1-D sequence, got shape {v.shape}")
    if len(v) < 2:
        raise ValueError(f"{name} needs at least 2 values, got {len(v)}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got NaN or infinity at index {int(np.argmin(np.isfinite(v)))}")
    return v


T_975_SMALL = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)  # dof 1..10
Z_975 = 1.959964


def t_quantile_975(dof: int) -> float:
    """Student's t at 97.5 % (a two-sided 95 % interval): tabulated to dof 10, beyond by the Cornish-Fisher
    expansion in 1/dof (better than 1e-4 there)."""
    if dof < 1:
        raise ValueError(f"a t quantile needs at least 1 degree of freedom, got {dof}")
    if dof <= len(T_975_SMALL):
        return T_975_SMALL[dof - 1]
    z, n = Z_975, float(dof)
    return (
        z
        + (z**3 + z) / (4 * n)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * n**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * n**3)
    )
