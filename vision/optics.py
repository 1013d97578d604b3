"""Optics planning for the wrist camera: depth of field, field of view, the f-number that keeps both
capture distances sharp once diffraction is counted, and the illuminance a shutter time needs.

Thin-lens model, lengths in mm. The circle of confusion is a blur *diameter* on the sensor (the
thesis sizes it in pixels: 1 px at the close-up distance, 5 px at the overview). The depth-of-field
borders are the standard thin-lens ones,

    near = s f^2 / (f^2 + N c (s - f)),    far = s f^2 / (f^2 - N c (s - f))   (infinity when <= 0),

which reproduce the thesis' Tables 3.1 and 3.2; eq. 2.9/2.10 as printed do not. A point at d seen
with the lens focused at s blurs to a disk of diameter f^2 |d - s| / (N d (s - f)). Diffraction
adds the Airy disk, 2.44 lambda N across (to its first dark ring); the two are summed in quadrature.
Illuminance for a shutter time t and ISO S is eq. 2.17, E = C N^2 / (t S); the thesis' Table 3.3
implies C = 250 (its text quotes 20.83, which gives a twelfth of its figures).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision.errors import OpticsError

AIRY_FACTOR = 2.44  # the Airy disk's diameter to its first dark ring, in wavelengths times the f-number
GREEN_NM = 550.0  # the middle of the visible band: where a monochrome sensor under white light is most sensitive
TABLE_3_3_CALIBRATION = 250.0  # the incident-light constant C that the thesis' Table 3.3 was computed with
F_NUMBERS = (1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 11.0, 16.0, 22.0, 32.0, 45.0, 64.0)  # the full stops a lens is marked in


QUANTITIES = {
    "focal_mm": "the focal length",
    "focus_mm": "the focus distance",
    "f_number": "the f-number",
    "coc_mm": "the circle of confusion",
    "object_mm": "the object distance",
    "wavelength_nm": "the wavelength",
    "distance_mm": "the working distance",
    "pixel_um": "the pixel size",
    "width_px": "the image width",
    "height_px": "the image height",
    "field_mm": "the field",
    "sensor_mm": "the sensor size",
    "allowed_px": "the allowed blur",
    "shutter_ms": "the shutter time",
    "iso": "the ISO",
    "calibration": "the light meter constant",
}


def _positive(**values: float) -> None:
    """Named as the quantity (focal_mm: "the focal length"): vision does not know a command's options."""
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise OpticsError(f"{QUANTITIES.get(name, name)} must be a positive number, got {value:g}")


def _beyond_focus(focal_mm: float, **distances: float) -> None:
    for name, value in distances.items():
        if value <= focal_mm:
            raise OpticsError(
                f"{QUANTITIES.get(name, name)} ({value:g} mm) must be beyond the focal length ({focal_mm:g} mm): "
                "nothing nearer is imaged"
            )


@dataclass(frozen=True)
class DepthOfField:
    focal_mm: float
    focus_mm: float
    f_number: float
    coc_mm: float
    near_mm: float
    far_mm: float  # math.inf beyond the hyperfocal distance
    hyperfocal_mm: float


def depth_of_field(focal_mm: float, focus_mm: float, f_number: float, coc_mm: float) -> DepthOfField:
    """The nearest and farthest object distances whose blur stays within `coc_mm` (a diameter)."""
    _positive(focal_mm=focal_mm, focus_mm=focus_mm, f_number=f_number, coc_mm=coc_mm)
    _beyond_focus(focal_mm, focus_mm=focus_mm)
    spread = f_number * coc_mm * (focus_mm - focal_mm)
    square = focal_mm * focal_mm
    near = focus_mm * square / (square + spread)
    far = focus_mm * square / (square - spread) if square > spread else math.inf
    return DepthOfField(focal_mm, focus_mm, f_number, coc_mm, near, far, square / (f_number * coc_mm) + focal_mm)


def defocus_blur_mm(focal_mm: float, focus_mm: float, f_number: float, object_mm: float) -> float:
    """The blur disk's diameter on the sensor of a point at `object_mm` with the lens focused at `focus_mm`."""
    _positive(focal_mm=focal_mm, focus_mm=focus_mm, f_number=f_number, object_mm=object_mm)
    _beyond_focus(focal_mm, focus_mm=focus_mm, object_mm=object_mm)
    return float(blur_diameter_mm(focal_mm, focus_mm, f_number, np.asarray(object_mm)))


def blur_diameter_mm(focal_mm: float, focus_mm: float, f_number: float, object_mm: np.ndarray) -> np.ndarray:
    """`defocus_blur_mm` for many points at once and unchecked (a renderer's depth map)."""
    return focal_mm * focal_mm * np.abs(object_mm - focus_mm) / (f_number * object_mm * (focus_mm - focal_mm))


def airy_diameter_mm(f_number: float, wavelength_nm: float = GREEN_NM) -> float:
    _positive(f_number=f_number, wavelength_nm=wavelength_nm)
    return AIRY_FACTOR * wavelength_nm * 1e-6 * f_number


def total_blur_mm(
    focal_mm: float, focus_mm: float, f_number: float, object_mm: float, wavelength_nm: float = GREEN_NM
) -> float:
    """Defocus and diffraction together (in quadrature)."""
    return math.hypot(
        defocus_blur_mm(focal_mm, focus_mm, f_number, object_mm), airy_diameter_mm(f_number, wavelength_nm)
    )


@dataclass(frozen=True)
class FieldOfView:
    focal_mm: float
    distance_mm: float
    width_mm: float
    height_mm: float
    mm_per_px: float


def field_of_view(focal_mm: float, distance_mm: float, image_px: tuple[int, int], pixel_um: float) -> FieldOfView:
    """What the sensor sees at `distance_mm` (thin lens: magnification f / (d - f))."""
    _positive(
        focal_mm=focal_mm, distance_mm=distance_mm, pixel_um=pixel_um, width_px=image_px[0], height_px=image_px[1]
    )
    _beyond_focus(focal_mm, distance_mm=distance_mm)
    scale = (distance_mm - focal_mm) / focal_mm * pixel_um * 1e-3  # mm on the object per pixel
    return FieldOfView(focal_mm, distance_mm, image_px[0] * scale, image_px[1] * scale, scale)


def working_distance_mm(focal_mm: float, field_mm: float, sensor_mm: float) -> float:
    """The object distance at which `sensor_mm` of sensor sees `field_mm` of the scene."""
    _positive(focal_mm=focal_mm, field_mm=field_mm, sensor_mm=sensor_mm)
    return focal_mm * (1.0 + field_mm / sensor_mm)


@dataclass(frozen=True)
class Distance:
    """A distance the camera must see sharply, and how much blur it allows there (px)."""

    object_mm: float
    allowed_px: float


@dataclass(frozen=True)
class ApertureCheck:
    f_number: float
    blur_px: tuple[float, ...]  # at each distance, in the order given
    airy_px: float
    sharp: bool


@dataclass(frozen=True)
class AperturePlan:
    checks: tuple[ApertureCheck, ...]
    best: ApertureCheck  # the f-number whose worst blur, relative to what each distance allows, is least
    sharp_range: tuple[float, float] | None  # the smallest and largest listed f-number that keep every distance sharp
    diffraction_limited: (
        bool  # no f-number does, and diffraction alone already exceeds what a distance allows at the best
    )

    def verdict(self) -> str:
        if self.sharp_range is not None:
            low, high = self.sharp_range
            return f"sharp at both distances from f/{low:g} to f/{high:g}"
        worst = ", ".join(f"{b:.1f} px" for b in self.best.blur_px)
        limited = (
            f"diffraction-limited: at f/{self.best.f_number:g} the Airy disk alone is {self.best.airy_px:.1f} px"
            if self.diffraction_limited
            else "no f-number is sharp enough"
        )
        return f"no f-number keeps every distance sharp; the best, f/{self.best.f_number:g}, blurs {worst} ({limited})"


def plan_aperture(
    focal_mm: float,
    focus_mm: float,
    distances: list[Distance],
    pixel_um: float,
    f_numbers: tuple[float, ...] = F_NUMBERS,
    wavelength_nm: float = GREEN_NM,
) -> AperturePlan:
    """Each f-number's blur at each distance with the lens focused at `focus_mm`, and which keep all sharp."""
    if not distances:
        raise OpticsError("at least one distance to keep sharp is needed")
    for d in distances:
        _positive(allowed_px=d.allowed_px)
    _positive(pixel_um=pixel_um)
    pixel_mm = pixel_um * 1e-3
    checks = []
    for n in f_numbers:
        blur = tuple(total_blur_mm(focal_mm, focus_mm, n, d.object_mm, wavelength_nm) / pixel_mm for d in distances)
        checks.append(
            ApertureCheck(
                n,
                blur,
                airy_diameter_mm(n, wavelength_nm) / pixel_mm,
                all(b <= d.allowed_px for b, d in zip(blur, distances, strict=True)),
            )
        )
    best = min(checks, key=lambda c: max(b / d.allowed_px for b, d in zip(c.blur_px, distances, strict=True)))
    sharp = [c.f_number for c in checks if c.sharp]
    limited = not sharp and best.airy_px > min(d.allowed_px for d in distances)
    return AperturePlan(tuple(checks), best, (min(sharp), max(sharp)) if sharp else None, limited)


def illuminance_lux(
    f_number: float, shutter_ms: float, iso: float, calibration: float = TABLE_3_3_CALIBRATION
) -> float:
    """Eq. 2.17: the incident light a correct exposure needs, E = C N^2 / (t S), t in seconds."""
    _positive(f_number=f_number, shutter_ms=shutter_ms, iso=iso, calibration=calibration)
    return calibration * f_number * f_number / (shutter_ms / 1000.0 * iso)
