"""Optics planning against the thesis' Tables 3.1-3.3, the diffraction verdict, and bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from tests.sims import ROOT
from vision.errors import OpticsError
from vision.optics import (
    Distance,
    airy_diameter_mm,
    defocus_blur_mm,
    depth_of_field,
    field_of_view,
    illuminance_lux,
    plan_aperture,
    working_distance_mm,
)

PIXEL_MM = 0.0044
F_NUMBERS = (4, 8, 16, 32, 64)
TABLE_3_1 = ((189.97, 180.90, 165.13, 140.61, 108.41), (271.74, 423.73, math.inf, math.inf, math.inf))  # 8 mm at 200 mm
TABLE_3_2 = (
    (289.80, 280.27, 262.97, 234.08, 191.91),
    (364.08, 462.97, 1013.51, math.inf, math.inf),
)  # 12 mm at 300 mm; f/4 printed 298.80


@pytest.mark.parametrize(("focal_mm", "focus_mm", "table"), [(8, 200, TABLE_3_1), (12, 300, TABLE_3_2)])
def test_depth_of_field_reproduces_tables_3_1_and_3_2(focal_mm, focus_mm, table) -> None:
    near, far = table
    for n, near_mm, far_mm in zip(F_NUMBERS, near, far, strict=True):
        assert depth_of_field(focal_mm, focus_mm, n, PIXEL_MM).near_mm == pytest.approx(near_mm, abs=0.01)  # 1 px
        got = depth_of_field(focal_mm, focus_mm, n, 5 * PIXEL_MM).far_mm  # 5 px
        assert got == far_mm if math.isinf(far_mm) else got == pytest.approx(far_mm, abs=0.01)


def test_the_blur_at_a_border_is_the_circle_of_confusion() -> None:
    field = depth_of_field(8, 200, 32, PIXEL_MM)
    assert defocus_blur_mm(8, 200, 32, field.near_mm) == pytest.approx(PIXEL_MM)
    assert defocus_blur_mm(8, 200, 32, field.far_mm) == pytest.approx(PIXEL_MM)
    assert defocus_blur_mm(8, 200, 32, 200) == 0.0


def test_illuminance_reproduces_table_3_3_with_its_implied_constant() -> None:
    table = {32: (4000, 2000, 1280, 640, 320), 64: (16000, 8000, 5120, 2560, 1280)}
    for n, row in table.items():
        for iso, lux in zip((3200, 6400, 10000, 20000, 40000), row, strict=True):
            assert illuminance_lux(n, 20, iso) == pytest.approx(lux)
    assert illuminance_lux(32, 20, 3200, calibration=20.83) == pytest.approx(4000 * 20.83 / 250)  # the text's constant


def test_at_f32_the_airy_disk_is_about_ten_pixels_and_the_thesis_plan_is_diffraction_limited() -> None:
    assert airy_diameter_mm(32) / PIXEL_MM == pytest.approx(9.76, abs=0.01)
    thesis = [Distance(160, 1), Distance(700, 5)]
    plan = plan_aperture(8, 200, thesis, 4.4)
    assert plan.sharp_range is None and plan.diffraction_limited
    assert "diffraction-limited" in plan.verdict()
    assert plan.best.f_number == 8 and plan.best.blur_px[0] > 1  # the least blur at the close-up is still over 1 px
    geometric = plan_aperture(
        8, 200, thesis, 4.4, wavelength_nm=1e-9
    )  # diffraction left out: the thesis' own conclusion
    assert geometric.sharp_range == (22, 64) and not geometric.diffraction_limited


def test_a_plan_that_can_be_met_names_its_f_number_range() -> None:
    plan = plan_aperture(8, 200, [Distance(190, 5), Distance(215, 5)], 4.4)
    assert plan.sharp_range is not None and plan.sharp_range[0] <= 8 <= plan.sharp_range[1]
    assert "sharp at both distances" in plan.verdict()


def test_field_of_view_and_working_distance_agree() -> None:
    view = field_of_view(8, 200, (1600, 1200), 4.4)
    assert view.width_mm == pytest.approx(1600 * 0.0044 * 192 / 8)
    assert working_distance_mm(8, view.width_mm, 1600 * 0.0044) == pytest.approx(200)


@pytest.mark.parametrize(
    ("call", "said"),
    [
        (lambda: depth_of_field(0, 200, 32, PIXEL_MM), "the focal length must be a positive number"),
        (lambda: depth_of_field(8, 6, 32, PIXEL_MM), "the focus distance (6 mm) must be beyond the focal length"),
        (lambda: depth_of_field(8, 200, -1, PIXEL_MM), "the f-number must be a positive number"),
        (lambda: plan_aperture(8, 200, [], 4.4), "at least one distance"),
        (lambda: illuminance_lux(32, 0, 3200), "the shutter time must be a positive number"),
    ],
)
def test_values_no_lens_has_are_refused_by_name(call, said) -> None:
    with pytest.raises(OpticsError, match=said.replace("(", r"\(").replace(")", r"\)")):
        call()


def _optics(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cell.cli", "optics", *argv], cwd=ROOT, capture_output=True, text=True, timeout=60
    )


def test_the_command_prints_the_table_and_json() -> None:
    table = _optics("dof", "--focal-mm", "8", "--distance-mm", "200", "--f-number", "4,32", "--far-coc-px", "5")
    assert table.returncode == 0 and "| 32 | 140.61 | infinity |" in table.stdout
    (row,) = json.loads(
        _optics("dof", "--focal-mm", "8", "--distance-mm", "200", "--f-number", "32", "--coc-px", "5", "--json").stdout
    )
    assert row["far_mm"] is None and row["near_mm"] == pytest.approx(depth_of_field(8, 200, 32, 5 * PIXEL_MM).near_mm)
    plan = json.loads(_optics("plan", "--focal-mm", "8", "--focus-mm", "200", "--json").stdout)
    assert plan["diffraction_limited"] and plan["sharp_range"] is None
    refused = _optics("dof", "--focal-mm", "8", "--distance-mm", "5")
    assert refused.returncode == 2 and "must be beyond the focal length" in refused.stderr
    assert _optics("plan", "--focal-mm", "8", "--focus-mm", "200", "--sharp", "160").returncode == 2  # no BLUR_PX
