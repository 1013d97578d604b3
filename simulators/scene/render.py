"""Renderer: what the wrist camera sees of a pallet, as a Mono8 image, with exact ground truth.

Rays are cast through every raw (distorted) pixel, so perspective and lens distortion are exact.
Pins are ray-traced with supersampling (their edges carry the accuracy), surfaces and markers are
texture-mapped. Then the optics: defocus from the thin-lens circle of confusion at each pixel's
depth (thesis eq. 2.7) combined with diffraction (Airy disk 2.44 lambda N), and the nuisances:
vignetting, shadows, glossy reflections, printed artwork and sensor noise. The materials of the pins
and bags and the light on them are an `Appearance`: the twin's own by default, or one of the looks
of real pins, bags and lamps in `APPEARANCES` (docs/simulator.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from simulators.scene.world import Chessboard, LaidBoard, Pallet, Pin, Sticker, Wicket
from vision.camera import CameraModel
from vision.conic import image_of_circle
from vision.geometry import Array, apply_transform, circle_points, invert_transform, make_transform, orthonormal_basis
from vision.optics import AIRY_FACTOR, airy_diameter_mm, blur_diameter_mm
from vision.report import ellipse_dict

FLOOR_ALBEDO = 0.35
WALL_ALBEDO = 0.55
OUTSIDE_ALBEDO = 0.18
HEAD_ALBEDO = 0.07
SHAFT_ALBEDO = 0.92
TEXTURE_PX_PER_MM = 2.0
MARKER_QUIET_ZONE = 0.25  # white border around the marker, as a fraction of its side
BOARD_ALBEDO = (0.06, 0.88)  # black and white squares of a matte print


@dataclass(frozen=True)
class Optics:
    """Lens settings; the lens focal length follows from the camera's image distance and the focus."""

    f_number: float = 8.0
    focus_distance_mm: float = 300.0
    wavelength_nm: float = 550.0

    def focal_length_mm(self, camera: CameraModel) -> float:
        image_distance_mm = _image_distance_mm(camera)
        return image_distance_mm * self.focus_distance_mm / (image_distance_mm + self.focus_distance_mm)

    def blur_circle_px(self, camera: CameraModel, depth_mm: Array) -> Array:
        """Thin-lens circle of confusion (diameter, px) of points at `depth_mm` from the lens."""
        c_mm = blur_diameter_mm(
            self.focal_length_mm(camera), self.focus_distance_mm, self.f_number, np.maximum(depth_mm, 1e-6)
        )
        return c_mm * 1000.0 / _pixel_size_um(camera)

    def airy_diameter_px(self, camera: CameraModel) -> float:
        return airy_diameter_mm(self.f_number, self.wavelength_nm) * 1000.0 / _pixel_size_um(camera)


def _pixel_size_um(camera: CameraModel) -> float:
    if camera.pixel_size_um is None:
        raise ValueError("the renderer needs the camera's pixel_size_um for its optics")
    return camera.pixel_size_um


def _image_distance_mm(camera: CameraModel) -> float:
    return _pixel_size_um(camera) * camera.focal_px / 1000.0


@dataclass(frozen=True)
class Nuisances:
    """Everything that makes a real image worse than the geometry; `scaled(k)` turns them up."""

    noise_sd: float = 2.0  # read noise, grey levels
    shot_noise: float = 0.15  # shot noise variance per grey level
    vignetting: float = 0.25  # relative fall-off at the image corner
    reflections: float = 1.0  # glossy streaks per wicket (mean count scale) and strength
    artwork: float = 0.5  # contrast of the printed artwork
    wrinkles: float = 1.0  # shading of the bag's wrinkles
    shadow: float = 0.0  # depth of a soft shadow band across the scene, 0..1
    exposure: float = 1.0

    def scaled(self, k: float) -> Nuisances:
        return Nuisances(
            noise_sd=self.noise_sd * k,
            shot_noise=self.shot_noise * k,
            vignetting=min(0.6, self.vignetting * k),
            reflections=self.reflections * k,
            artwork=min(1.0, self.artwork * k),
            wrinkles=self.wrinkles * k,
            shadow=self.shadow,
            exposure=self.exposure,
        )


HARSH = Nuisances().scaled(2.0)


@dataclass(frozen=True)
class Appearance:
    """The materials of the pins and bags and the light on them; the default is the twin's own look.

    The pin's surfaces reflect `ambient + (1 - ambient) cos i` of their albedo, i the angle of
    incidence of the lamp's light, plus a glossy head's highlight (Blinn-Phong). The bag's texture
    is its radiance under the ring light, seen face-on; an off-axis lamp scales it by the same law.
    """

    head_albedo: float = HEAD_ALBEDO
    rim_albedo: float = HEAD_ALBEDO * 1.3  # the head's cylindrical rim, turned smoother than its faces
    head_gloss: float = 0.0  # peak of the head's specular highlight, in units of a white matte surface
    head_shininess: float = 40.0  # Blinn-Phong exponent: the highlight's narrowness
    shaft_albedo: float = SHAFT_ALBEDO
    shaft_ribs: float = 0.0  # depth of the shading of moulded rings along the shaft, 0..1
    shaft_rib_pitch_mm: float = 1.5
    shaft_dirt: float = 0.0  # darkening of grime blotches on the shaft, 0..1
    bag_albedo: float = 0.78
    print_items: float = 1.0  # how many printed shapes and lines, as a multiple of the twin's
    lamp: tuple[float, float, float] | None = None  # toward an off-axis lamp, pallet frame; None: the ring light
    ambient: float = 0.25  # share of the light that comes from everywhere (the hall, reflections)

    def lamp_direction(self) -> Array | None:
        return None if self.lamp is None else np.asarray(self.lamp, float) / np.linalg.norm(self.lamp)


APPEARANCES = {
    "twin": Appearance(),
    "matte-rim": Appearance(rim_albedo=HEAD_ALBEDO),
    "glossy-head": Appearance(rim_albedo=HEAD_ALBEDO, head_gloss=1.2, head_shininess=12.0),
    "grey-ribbed-shaft": Appearance(shaft_albedo=0.4, shaft_ribs=0.5),
    "dirty-dark-shaft": Appearance(shaft_albedo=0.22, shaft_dirt=0.6),
    "dark-bag": Appearance(bag_albedo=0.3, print_items=0.5),
    "plain-white-bag": Appearance(bag_albedo=0.95, print_items=0.0),
    "busy-print": Appearance(print_items=10.0),
    "side-lamp": Appearance(lamp=(0.55, -0.35, 0.76), ambient=0.35, head_gloss=0.5),
}


@dataclass
class RenderResult:
    image: np.ndarray
    truth: dict
    depth: np.ndarray = field(repr=False)


@lru_cache(maxsize=8)
def _camera_rays(camera_key: tuple) -> np.ndarray:
    size, k, dist = camera_key
    camera = CameraModel(size, np.array(k).reshape(3, 3), np.array(dist))
    return camera.pixel_grid_rays().astype(np.float32)


def camera_rays(camera: CameraModel) -> np.ndarray:
    key = (tuple(camera.image_size), tuple(camera.camera_matrix.ravel()), tuple(camera.dist_coeffs))
    return _camera_rays(key)


# --- textures -------------------------------------------------------------------------------------


@lru_cache(maxsize=256)
def _marker_texture(dictionary: str, marker_id: int) -> np.ndarray:
    """The printed marker with its white quiet zone, as float32 reflectance."""
    aruco_dict = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    modules = aruco_dict.markerSize + 2
    side = modules * 24
    marker = cv2.aruco.generateImageMarker(aruco_dict, marker_id, side)
    border = int(round(side * MARKER_QUIET_ZONE))
    sticker = cv2.copyMakeBorder(marker, border, border, border, border, cv2.BORDER_CONSTANT, value=255)
    return (sticker.astype(np.float32) / 255.0) * 0.86 + 0.04


def _bag_texture(wicket: Wicket, seed: int, nuisances: Nuisances, appearance: Appearance) -> np.ndarray:
    """Reflectance of a wicket's top bag: wrinkle shading, printed artwork, glossy streaks.

    The wrinkles' shading and the inks darken in proportion to the film's own albedo; the glossy
    streaks are the film's surface reflection, the same on any film."""
    rng = np.random.default_rng([seed, wicket.index, 7919])
    w = int(wicket.recipe.wicket.width_mm * TEXTURE_PX_PER_MM)
    h = int(wicket.recipe.wicket.length_mm * TEXTURE_PX_PER_MM)
    base = np.full((h, w), appearance.bag_albedo, np.float32)
    relative = appearance.bag_albedo / Appearance.bag_albedo
    # Wrinkles: smooth random shading.
    coarse = rng.normal(0.0, 1.0, (max(2, h // 40), max(2, w // 40))).astype(np.float32)
    shading = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    base += 0.05 * relative * nuisances.wrinkles * shading
    # Printed artwork: blocks, discs and lettering in grey levels (mono camera), away from the marker.
    if nuisances.artwork > 0 and appearance.print_items > 0:
        ink = np.zeros((h, w), np.uint8)  # 255 = full ink
        for _ in range(round(int(rng.integers(3, 9)) * appearance.print_items)):
            level = int(rng.integers(50, 255))
            x, y = int(rng.integers(0, w)), int(rng.integers(h // 3, h))
            if rng.random() < 0.5:
                cv2.rectangle(
                    ink, (x, y), (x + int(rng.integers(20, w // 2 + 21)), y + int(rng.integers(10, 80))), level, -1
                )
            else:
                cv2.circle(ink, (x, y), int(rng.integers(10, 60)), level, -1)
        for _ in range(round(int(rng.integers(1, 4)) * appearance.print_items)):
            org = (int(rng.integers(0, max(1, w - 200))), int(rng.integers(h // 2, h)))
            cv2.putText(
                ink,
                "SOFT BABY",
                org,
                cv2.FONT_HERSHEY_SIMPLEX,
                float(rng.uniform(0.8, 2.5)),
                int(rng.integers(150, 255)),
                3,
            )
        base -= relative * nuisances.artwork * 0.6 * ink.astype(np.float32) / 255.0
    # Glossy reflections: thin bright curved streaks along the wrinkles.
    streaks = np.zeros_like(base)
    count = rng.poisson(4.0 * nuisances.reflections) if nuisances.reflections > 0 else 0
    for _ in range(count):
        x0, y0 = rng.uniform(0, w), rng.uniform(0, h)
        angle = rng.uniform(0, math.pi)
        length = rng.uniform(0.2, 0.8) * max(w, h)
        bend = rng.uniform(-0.3, 0.3)
        t = np.linspace(-0.5, 0.5, 24)
        xs = x0 + t * length * math.cos(angle) - bend * length * t * t * math.sin(angle)
        ys = y0 + t * length * math.sin(angle) + bend * length * t * t * math.cos(angle)
        pts = np.column_stack([xs, ys]).astype(np.int32)
        cv2.polylines(streaks, [pts], False, float(rng.uniform(0.3, 0.8)), int(rng.integers(2, 7)))
    streaks = np.asarray(cv2.GaussianBlur(streaks, (0, 0), 1.5), dtype=np.float32)
    base += min(1.0, nuisances.reflections) * streaks * 1.2
    return np.clip(base, 0.02, 1.6)


# --- ray casting ----------------------------------------------------------------------------------


class _Frame:
    """Buffers of one render: radiance and depth (distance along the ray) per raw pixel."""

    def __init__(self, camera: CameraModel, T_pallet_camera: Array) -> None:
        self.camera = camera
        self.T_pallet_camera = T_pallet_camera
        self.T_camera_pallet = invert_transform(T_pallet_camera)
        self.rays_cam = camera_rays(camera)
        rotation = T_pallet_camera[:3, :3].astype(np.float32)
        self.rays = self.rays_cam @ rotation.T  # pallet frame
        self.origin = T_pallet_camera[:3, 3].astype(np.float32)
        shape = (camera.height, camera.width)
        self.radiance = np.full(shape, OUTSIDE_ALBEDO * 0.6, np.float32)
        self.depth = np.full(shape, np.inf, np.float32)

    def bbox(self, points_pallet: Array, margin: int = 4) -> tuple[slice, slice] | None:
        """Pixel rows and columns that can see these points (None when none is in front or in view)."""
        cam = apply_transform(self.T_camera_pallet, points_pallet)
        front = cam[:, 2] > 1.0
        if not front.any():
            return None
        px = self.camera.project(cam[front])
        if not front.all():
            # Straddling the camera's plane: the part in front is bounded by the front points and where
            # each segment to a point behind crosses z = 1 (projected without distortion, which folds
            # far outside the view); a pin far off to the side no longer costs a whole-image trace.
            f, b = cam[front], cam[~front]
            share = (f[:, None, 2] - 1.0) / (f[:, None, 2] - b[None, :, 2])
            cut = (f[:, None, :] + share[..., None] * (b[None, :, :] - f[:, None, :])).reshape(-1, 3)
            pinhole = cut @ self.camera.camera_matrix.T
            px = np.vstack([px, np.clip(pinhole[:, :2] / pinhole[:, 2:], -1e6, 1e6)])
        u0, v0 = np.floor(px.min(axis=0)).astype(int) - margin
        u1, v1 = np.ceil(px.max(axis=0)).astype(int) + margin
        u0, v0 = max(u0, 0), max(v0, 0)
        u1, v1 = min(u1, self.camera.width), min(v1, self.camera.height)
        if u0 >= u1 or v0 >= v1:
            return None
        return slice(v0, v1), slice(u0, u1)

    def plane(self, rows: slice, cols: slice, T_pallet_local: Array) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distance along the ray and local (x, y) where the rays of a window meet a local z = 0 plane."""
        local = invert_transform(T_pallet_local).astype(np.float32)
        d = self.rays[rows, cols] @ local[:3, :3].T
        o = local[:3, :3] @ self.origin + local[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[2] / d[..., 2]
        t = np.where(t > 0, t, np.inf).astype(np.float32)
        x = o[0] + t * d[..., 0]
        y = o[1] + t * d[..., 1]
        return t, x, y

    def paint(self, rows: slice, cols: slice, t: np.ndarray, value: np.ndarray) -> None:
        window_depth = self.depth[rows, cols]
        closer = t < window_depth
        np.copyto(window_depth, t, where=closer)
        np.copyto(self.radiance[rows, cols], value, where=closer)


def _draw_pallet(frame: _Frame, pallet: Pallet) -> None:
    x_max, y_max = pallet.inner_mm
    # Floor of the cell (outside) and of the pallet (inside), then the four walls.
    rows, cols = slice(0, frame.camera.height), slice(0, frame.camera.width)
    t, x, y = frame.plane(rows, cols, np.eye(4))
    inside = (x >= 0) & (x <= x_max) & (y >= 0) & (y <= y_max)
    planks = 0.9 + 0.1 * np.cos(x / 95.0 * 2 * math.pi) ** 2
    frame.paint(rows, cols, t, np.where(inside, FLOOR_ALBEDO * planks, OUTSIDE_ALBEDO).astype(np.float32))
    height = pallet.wall_height_mm
    walls = [
        (np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]]), (0, x_max)),  # y = 0
        (np.array([[1, 0, 0, 0], [0, 0, -1, y_max], [0, 1, 0, 0], [0, 0, 0, 1.0]]), (0, x_max)),  # y = max
        (np.array([[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]]), (0, y_max)),  # x = 0
        (np.array([[0, 0, 1, x_max], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]]), (0, y_max)),  # x = max
    ]
    for T, (lo, hi) in walls:
        corners = apply_transform(T, np.array([[lo, 0, 0], [hi, 0, 0], [hi, height, 0], [lo, height, 0.0]]))
        box = frame.bbox(corners)
        if box is None:
            continue
        t, a, b = frame.plane(*box, T)
        on_wall = (a >= lo) & (a <= hi) & (b >= 0) & (b <= height)
        frame.paint(*box, np.where(on_wall, t, np.inf), np.full(t.shape, WALL_ALBEDO, np.float32))


def _sample(texture: np.ndarray, x_px: np.ndarray, y_px: np.ndarray) -> np.ndarray:
    return cv2.remap(
        texture, x_px.astype(np.float32), y_px.astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )


def _draw_wicket(
    frame: _Frame, wicket: Wicket, seed: int, nuisances: Nuisances, appearance: Appearance, cache: dict
) -> None:
    box = frame.bbox(wicket.footprint)
    if box is None:
        return
    t, x, y = frame.plane(*box, wicket.T_pallet_marker)
    corners = wicket.footprint_local
    x0, y0 = corners[0, 0], corners[0, 1]
    inside = (x >= x0) & (x <= corners[2, 0]) & (y >= y0) & (y <= corners[2, 1])
    if not inside.any():
        return
    key = (seed, wicket.index, nuisances, appearance)
    if key not in cache:
        cache[key] = _bag_texture(wicket, seed, nuisances, appearance)
    texture = cache[key]
    # Texture rows run along +y of the marker frame; the marker frame's y is "up" in the print, so flip.
    tex = _sample(texture, (x - x0) * TEXTURE_PX_PER_MM, (corners[2, 1] - y) * TEXTURE_PX_PER_MM)
    # The marker sticker (with its quiet zone) is printed on the bag around the marker frame's origin.
    on_sticker, printed = _on_sticker(
        x, y, wicket.recipe.marker.dictionary, wicket.recipe.marker.id, wicket.recipe.marker.size_mm
    )
    tex = np.where(on_sticker, printed, tex)
    lamp = appearance.lamp_direction()
    if lamp is not None:
        cos_lamp = max(float(wicket.T_pallet_marker[:3, 2] @ lamp), 0.0)
        tex = tex * (appearance.ambient + (1 - appearance.ambient) * cos_lamp)
    frame.paint(*box, np.where(inside, t, np.inf), tex.astype(np.float32))


def _on_sticker(
    x: np.ndarray, y: np.ndarray, dictionary: str, marker_id: int, size_mm: float
) -> tuple[np.ndarray, np.ndarray]:
    """Which of these points (marker frame, mm) lie on the marker's sticker, and its print there."""
    sticker = _marker_texture(dictionary, marker_id)
    half = size_mm * (0.5 + MARKER_QUIET_ZONE)
    scale = sticker.shape[1] / (2 * half)
    return (np.abs(x) <= half) & (np.abs(y) <= half), _sample(
        sticker, (x + half) * scale - 0.5, (half - y) * scale - 0.5
    )


def _draw_sticker(frame: _Frame, sticker: Sticker) -> None:
    half = sticker.size_mm * (0.5 + MARKER_QUIET_ZONE)
    box = frame.bbox(
        apply_transform(
            sticker.T_pallet_marker,
            np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0.0]]),
        )
    )
    if box is None:
        return
    t, x, y = frame.plane(*box, sticker.T_pallet_marker)
    inside, printed = _on_sticker(x, y, sticker.dictionary, sticker.marker_id, sticker.size_mm)
    frame.paint(*box, np.where(inside, t, np.inf), printed.astype(np.float32))


def _square_wave_box(x: np.ndarray, width: np.ndarray, period_half: float) -> np.ndarray:
    """The mean over [x - width/2, x + width/2] of a square wave of +-1 that is +1 on [0, period_half)."""

    def integral(t: np.ndarray) -> np.ndarray:
        return period_half - np.abs(np.mod(t, 2 * period_half) - period_half)

    width = np.maximum(width, 1e-6)
    return (integral(x + width / 2) - integral(x - width / 2)) / width


def chessboard_albedo(board: Chessboard, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which pixels of a grid seeing the board plane at (x, y) (board mm) see the board, and its print
    there: the checker box-filtered over each pixel's footprint in closed form (the checker is a product
    of two square waves, and so is its box filter), with the white margin round it."""
    footprint_x = np.abs(np.gradient(x, axis=1)) + np.abs(np.gradient(x, axis=0))
    footprint_y = np.abs(np.gradient(y, axis=1)) + np.abs(np.gradient(y, axis=0))
    s = board.square_mm
    checker = _square_wave_box(x + s, footprint_x, s) * _square_wave_box(
        y + s, footprint_y, s
    )  # +1 on the first square
    dark, light = BOARD_ALBEDO
    albedo = (light + dark) / 2 - (light - dark) / 2 * checker  # the first square (at the origin's -x, -y) is black
    cols, rows = board.squares
    inside_squares = (x > -s) & (x < (cols - 1) * s) & (y > -s) & (y < (rows - 1) * s)
    margin = board.margin_mm
    on_board = (x > -s - margin) & (x < (cols - 1) * s + margin) & (y > -s - margin) & (y < (rows - 1) * s + margin)
    return on_board, np.where(inside_squares, albedo, light)


def _draw_board(frame: _Frame, laid: LaidBoard) -> None:
    board = laid.board
    s, margin = board.square_mm, board.margin_mm
    low, high = -s - margin, np.array(board.squares) * s - s + margin
    corners = np.array([[low, low, 0.0], [high[0], low, 0.0], [high[0], high[1], 0.0], [low, high[1], 0.0]])
    box = frame.bbox(apply_transform(laid.T_pallet_board, corners))
    if box is None:
        return
    t, x, y = frame.plane(*box, laid.T_pallet_board)
    if min(t.shape) < 2:
        return
    on_board, albedo = chessboard_albedo(board, x, y)
    frame.paint(*box, np.where(on_board, t, np.inf), albedo.astype(np.float32))


@lru_cache(maxsize=1)
def _grime() -> np.ndarray:
    """Blotches of grime, 0..1, over the shaft's surface unrolled: 64 columns round it, a row per 0.5 mm."""
    rng = np.random.default_rng(6151)
    coarse = rng.normal(0.0, 1.0, (32, 8)).astype(np.float32)
    smooth = cv2.resize(coarse, (64, 256), interpolation=cv2.INTER_CUBIC)
    blotches = np.clip(smooth - 0.3, 0.0, 1.0)
    blotches.flags.writeable = False
    return blotches


def _shaft_albedo(appearance: Appearance, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray | float:
    """The shaft's albedo at points on it (pin frame, mm): the grooves between moulded rings shade
    darker, grime darkens in blotches."""
    if appearance.shaft_ribs == 0 and appearance.shaft_dirt == 0:
        return appearance.shaft_albedo
    ribs = 0.5 * (1.0 - np.cos(2 * math.pi * z / appearance.shaft_rib_pitch_mm))
    grime = _grime()
    column = ((np.arctan2(y, x) + math.pi) / (2 * math.pi) * grime.shape[1]).astype(int) % grime.shape[1]
    row = (np.abs(z) * 2).astype(int) % grime.shape[0]
    return (
        appearance.shaft_albedo
        * (1.0 - appearance.shaft_ribs * ribs)
        * (1.0 - appearance.shaft_dirt * grime[row, column])
    )


def _intersect_pin(
    o: np.ndarray, d: np.ndarray, pin: Pin, appearance: Appearance, lamp: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Distance along the rays to a pin (inf for a miss) and the radiance there.

    `o` is the ray origin (3,) and `d` the unit directions (..., 3), both in the pin's frame:
    origin at the top centre, z along the axis; `lamp` points toward the lamp in that frame, None
    for the ring light at the camera.
    """
    r = pin.top_diameter_mm / 2
    rs = pin.shaft_diameter_mm / 2
    th = pin.head_thickness_mm
    best = np.full(d.shape[:-1], np.inf, np.float32)
    shade = np.zeros(d.shape[:-1], np.float32)
    ambient = appearance.ambient

    def lit(
        hit: np.ndarray,
        nx: np.ndarray | float,
        ny: np.ndarray | float,
        nz: np.ndarray | float,
        albedo: np.ndarray | float,
        glossy: bool,
    ) -> None:
        """The radiance of one surface's hits, from its outward normal there."""
        dx, dy, dz = d[..., 0][hit], d[..., 1][hit], d[..., 2][hit]
        facing = nx * dx + ny * dy + nz * dz  # negative where the outward side faces the camera
        if lamp is None:
            incidence = np.abs(facing)
            alignment = incidence  # the highlight's half vector is the viewing ray
        else:
            side = np.where(facing > 0, -1.0, 1.0)  # the side the camera sees
            incidence = np.maximum(side * (nx * lamp[0] + ny * lamp[1] + nz * lamp[2]), 0.0)
            hx, hy, hz = lamp[0] - dx, lamp[1] - dy, lamp[2] - dz
            alignment = np.maximum(side * (nx * hx + ny * hy + nz * hz), 0.0) / np.sqrt(hx * hx + hy * hy + hz * hz)
            alignment = np.where(incidence > 0, alignment, 0.0)
        value = albedo * (ambient + (1 - ambient) * incidence)
        if glossy and appearance.head_gloss > 0:
            value = value + appearance.head_gloss * alignment**appearance.head_shininess
        shade[hit] = value

    def disk(z_plane: float, r_in: float, r_out: float, normal_z: float, albedo: float) -> None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (z_plane - o[2]) / d[..., 2]
        px = o[0] + t * d[..., 0]
        py = o[1] + t * d[..., 1]
        rho2 = px * px + py * py
        hit = (t > 0) & (rho2 <= r_out * r_out) & (rho2 >= r_in * r_in) & (t < best)
        best[hit] = t[hit]
        lit(hit, 0.0, 0.0, normal_z, albedo, glossy=True)

    def tube(radius: float, z_lo: float, z_hi: float, shaft: bool) -> None:
        a = d[..., 0] ** 2 + d[..., 1] ** 2
        b = 2 * (o[0] * d[..., 0] + o[1] * d[..., 1])
        c = o[0] ** 2 + o[1] ** 2 - radius * radius
        disc = b * b - 4 * a * c
        ok = (disc >= 0) & (a > 1e-12)
        sq = np.sqrt(np.where(ok, disc, 0))
        for sign in (-1.0, 1.0):
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (-b + sign * sq) / (2 * a)
            z = o[2] + t * d[..., 2]
            hit = ok & (t > 0) & (z >= z_lo) & (z <= z_hi) & (t < best)
            if not hit.any():
                continue
            nx = (o[0] + t * d[..., 0]) / radius
            ny = (o[1] + t * d[..., 1]) / radius
            best[hit] = t[hit]
            albedo = _shaft_albedo(appearance, nx[hit], ny[hit], z[hit]) if shaft else appearance.rim_albedo
            lit(hit, nx[hit], ny[hit], 0.0, albedo, glossy=not shaft)

    disk(0.0, 0.0, r, 1.0, appearance.head_albedo)  # upper face of the head
    tube(r, -th, 0.0, shaft=False)  # rim of the head
    disk(-th, rs, r, -1.0, appearance.head_albedo)  # lower face of the head
    tube(rs, -th - pin.shaft_length_mm, -th, shaft=True)  # the shaft
    return best, shade


def _pin_frame(pin: Pin) -> Array:
    x, y = orthonormal_basis(pin.axis)
    return make_transform(np.column_stack([x, y, pin.axis]), pin.top_center)


def _pin_outline(pin: Pin, samples: int = 72) -> Array:
    """Points on the head rims and the shaft end, pallet frame: what bounds the pin's image."""
    rim = circle_points(pin.top_center, pin.axis, pin.top_diameter_mm / 2, samples)
    low = rim - pin.head_thickness_mm * pin.axis
    shaft_end = circle_points(
        pin.top_center - (pin.head_thickness_mm + pin.shaft_length_mm) * pin.axis,
        pin.axis,
        pin.shaft_diameter_mm / 2,
        8,
    )
    return np.vstack([rim, low, shaft_end])


def _nearest_possible_mm(frame: _Frame, pin: Pin) -> float:
    """A lower bound of the distance from the camera to any point of the pin: its bounding sphere's near side."""
    length_mm = pin.head_thickness_mm + pin.shaft_length_mm
    center = pin.top_center - length_mm / 2 * pin.axis
    radius_mm = math.hypot(length_mm / 2, max(pin.top_diameter_mm, pin.shaft_diameter_mm) / 2)
    return float(np.linalg.norm(center - frame.origin)) - radius_mm


def _draw_pin(frame: _Frame, pin: Pin, appearance: Appearance) -> None:
    box = frame.bbox(_pin_outline(pin), margin=3)
    if box is None:
        return
    rows, cols = box
    if frame.depth[rows, cols].max() < _nearest_possible_mm(frame, pin):  # hidden behind what is drawn (a layer below)
        return
    h, w = rows.stop - rows.start, cols.stop - cols.start
    span = max(h, w)
    ss = 4 if span > 120 else 3
    # Supersample positions (raw pixel coordinates), rays interpolated from the per-pixel ray grid.
    offsets = (np.arange(ss) + 0.5) / ss - 0.5
    us = (cols.start + np.arange(w)[:, None] + offsets[None, :]).ravel()
    vs = (rows.start + np.arange(h)[:, None] + offsets[None, :]).ravel()
    map_u, map_v = np.meshgrid(us.astype(np.float32), vs.astype(np.float32))
    rays = np.asarray(
        cv2.remap(frame.rays, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), dtype=np.float32
    )
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    T_local = invert_transform(_pin_frame(pin)).astype(np.float32)
    d = rays @ T_local[:3, :3].T
    o = T_local[:3, :3] @ frame.origin + T_local[:3, 3]
    lamp = appearance.lamp_direction()
    t, shade = _intersect_pin(o, d, pin, appearance, None if lamp is None else T_local[:3, :3] @ lamp)
    # Depth test per sample against the surface behind (per pixel), then average the samples.
    background_depth = np.repeat(np.repeat(frame.depth[rows, cols], ss, axis=0), ss, axis=1)
    background = np.repeat(np.repeat(frame.radiance[rows, cols], ss, axis=0), ss, axis=1)
    visible = t < background_depth
    samples = np.where(visible, shade, background)
    radiance = samples.reshape(h, ss, w, ss).mean(axis=(1, 3))
    covered = visible.reshape(h, ss, w, ss).any(axis=(1, 3))
    nearest = np.where(visible, t, np.inf).reshape(h, ss, w, ss).min(axis=(1, 3))
    frame.radiance[rows, cols] = np.where(covered, radiance, frame.radiance[rows, cols])
    frame.depth[rows, cols] = np.where(covered, nearest, frame.depth[rows, cols])


# --- optics and sensor ----------------------------------------------------------------------------


def _psf_blur(image: np.ndarray, blur_circle_px: float, airy_px: float) -> np.ndarray:
    out = image
    if blur_circle_px >= 1.0:
        radius = blur_circle_px / 2
        n = int(math.ceil(radius))
        yy, xx = np.mgrid[-n : n + 1, -n : n + 1]
        # Area-weighted disk so that small circles of confusion blur by the right amount.
        kernel = np.clip(radius + 0.5 - np.hypot(xx, yy), 0.0, 1.0).astype(np.float32)
        out = cv2.filter2D(out, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REPLICATE)
    sigma = math.hypot(0.42 / AIRY_FACTOR * airy_px, 0.0 if blur_circle_px >= 1.0 else blur_circle_px / 4)
    if sigma > 0.2:
        out = cv2.GaussianBlur(out, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    return out


def _apply_optics(frame: _Frame, optics: Optics) -> np.ndarray:
    z = frame.depth * frame.rays_cam[..., 2]
    finite = np.isfinite(z)
    z = np.where(finite, z, np.nanmax(np.where(finite, z, np.nan)) if finite.any() else optics.focus_distance_mm)
    circle = optics.blur_circle_px(frame.camera, z)
    levels = np.round(np.log1p(circle / 0.5) / np.log1p(0.3)).astype(np.int32)
    out = np.empty_like(frame.radiance)
    for level in np.flatnonzero(np.bincount(levels.ravel())):  # the levels present, in order (none is negative)
        mask = levels == level
        value = float(np.median(circle[mask]))
        rows, cols = _extent(mask.any(axis=1)), _extent(mask.any(axis=0))
        pad = int(value) + 8
        r0, r1 = max(rows[0] - pad, 0), min(rows[1] + pad + 1, out.shape[0])
        c0, c1 = max(cols[0] - pad, 0), min(cols[1] + pad + 1, out.shape[1])
        blurred = _psf_blur(frame.radiance[r0:r1, c0:c1], value, optics.airy_diameter_px(frame.camera))
        np.copyto(out[r0:r1, c0:c1], blurred, where=mask[r0:r1, c0:c1])
    return out


def _extent(present: np.ndarray) -> tuple[int, int]:
    """The first and last index where `present` holds (it holds somewhere)."""
    return int(np.argmax(present)), len(present) - 1 - int(np.argmax(present[::-1]))


def _shadow(frame: _Frame, strength: float, seed: int) -> np.ndarray:
    """A soft band of shadow on the scene (the arm between the light and the pallet), world-fixed."""
    rng = np.random.default_rng([seed, 31])
    points = frame.origin + frame.depth[..., None] * frame.rays
    angle = rng.uniform(0, math.pi)
    offset = rng.uniform(200, 900)
    distance = points[..., 0] * math.cos(angle) + points[..., 1] * math.sin(angle) - offset
    width = rng.uniform(60, 160)
    inside = 1.0 / (1.0 + np.exp(np.clip((np.abs(distance) - width) / 15.0, -50.0, 50.0)))
    inside = np.where(np.isfinite(inside), inside, 0.0)
    return (1.0 - strength * inside).astype(np.float32)


@lru_cache(maxsize=4)
def _vignetting(h: int, w: int, strength: float) -> np.ndarray:
    """The relative illumination of each pixel (the same for every frame of a camera)."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    falloff = 1.0 - strength * r2
    falloff.flags.writeable = False
    return falloff


def _sensor(radiance: np.ndarray, nuisances: Nuisances, rng: np.random.Generator) -> np.ndarray:
    signal = radiance * _vignetting(*radiance.shape, nuisances.vignetting) * 235.0 * nuisances.exposure
    signal = np.maximum(signal, 0.0)
    sd = np.sqrt(nuisances.noise_sd**2 + nuisances.shot_noise * signal)
    noisy = signal + rng.standard_normal(signal.shape, dtype=np.float32) * sd
    return np.clip(np.round(noisy), 0, 255).astype(np.uint8)


# --- truth ----------------------------------------------------------------------------------------


def scene_truth(pallet: Pallet, camera: CameraModel, T_pallet_camera: Array) -> dict:
    """Ground truth in the camera frame for every wicket and pin in front of the camera."""
    T_cam_pallet = invert_transform(T_pallet_camera)
    wickets = []
    for wicket in pallet.wickets:
        T_cam_marker = T_cam_pallet @ wicket.T_pallet_marker
        center = T_cam_marker[:3, 3]
        if center[2] <= 0:
            continue
        marker_x = T_cam_marker[:3, 0]
        pins = []
        for pin in wicket.pins:
            top = apply_transform(T_cam_pallet, pin.top_center)
            axis = T_cam_pallet[:3, :3] @ pin.axis
            grip = top - pin.grip_offset_mm * axis
            u, v = camera.project(top)[0]
            pins.append(
                {
                    "top_center_mm": top.tolist(),
                    "axis": axis.tolist(),
                    "theta_deg": math.degrees(math.acos(max(-1.0, min(1.0, -float(axis[2]))))),
                    "grip_point_mm": grip.tolist(),
                    "pixel": [float(u), float(v)],
                    "in_image": bool(0 <= u < camera.width and 0 <= v < camera.height and top[2] > 0),
                    "ellipse_px": ellipse_dict(image_of_circle(camera.project, top, axis, pin.top_diameter_mm / 2))
                    if top[2] > 0
                    else None,
                    "tilt_in_pallet_deg": pin.tilt_deg,
                }
            )
        u, v = camera.project(center)[0]
        wickets.append(
            {
                "index": wicket.index,
                "layer": wicket.layer,
                "recipe": wicket.recipe.name,
                "marker_id": wicket.recipe.marker.id,
                "marker_center_mm": center.tolist(),
                "marker_yaw_deg": math.degrees(math.atan2(marker_x[1], marker_x[0])),
                "T_camera_marker": T_cam_marker.tolist(),
                "marker_in_image": bool(0 <= u < camera.width and 0 <= v < camera.height),
                "pins": pins,
            }
        )
    return {"T_pallet_camera": np.asarray(T_pallet_camera).tolist(), "wickets": wickets}


# --- entry point ----------------------------------------------------------------------------------


class Renderer:
    """Renders views of pallets; keeps the bag textures of the pallets it has seen."""

    def __init__(
        self,
        camera: CameraModel,
        optics: Optics | None = None,
        nuisances: Nuisances | None = None,
        appearance: Appearance | None = None,
    ) -> None:
        self.camera = camera
        self.optics = optics or Optics()
        self.nuisances = nuisances or Nuisances()
        self.appearance = appearance or Appearance()
        self._textures: dict = {}

    def render(
        self, pallet: Pallet, T_pallet_camera: Array, seed: int = 0, extra_pins: tuple[Pin, ...] = ()
    ) -> RenderResult:
        """One image of `pallet` from a camera at `T_pallet_camera`; `seed` draws the noise and shadow."""
        radiance, frame = self.radiance(pallet, T_pallet_camera, seed, extra_pins)
        image = self.expose(radiance, pallet.seed, seed)
        return RenderResult(image, scene_truth(pallet, self.camera, frame.T_pallet_camera), frame.depth)

    def radiance(
        self, pallet: Pallet, T_pallet_camera: Array, seed: int = 0, extra_pins: tuple[Pin, ...] = ()
    ) -> tuple[np.ndarray, _Frame]:
        """The light reaching the sensor (before its noise): the same for every exposure of one scene and pose."""
        frame = _Frame(self.camera, np.asarray(T_pallet_camera, dtype=float))
        _draw_pallet(frame, pallet)
        for sticker in pallet.stickers:
            _draw_sticker(frame, sticker)
        for board in pallet.boards:
            _draw_board(frame, board)
        camera_position = frame.origin.astype(float)
        for wicket in sorted(pallet.wickets, key=lambda w: w.layer):
            _draw_wicket(frame, wicket, pallet.seed, self.nuisances, self.appearance, self._textures)
        pins = [pin for wicket in pallet.wickets for pin in wicket.pins] + list(extra_pins)
        for pin in sorted(pins, key=lambda p: -np.linalg.norm(p.top_center - camera_position)):
            _draw_pin(frame, pin, self.appearance)
        radiance = _apply_optics(frame, self.optics)
        if self.nuisances.shadow > 0:
            radiance *= _shadow(frame, self.nuisances.shadow, seed)
        return radiance, frame

    def expose(self, radiance: np.ndarray, pallet_seed: int, noise_seed: int) -> np.ndarray:
        """The sensor's image of this light: its read and shot noise drawn afresh for each `noise_seed`."""
        return _sensor(radiance, self.nuisances, np.random.default_rng([noise_seed, pallet_seed, 101]))
