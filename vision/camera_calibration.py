"""Camera calibration from views of a chessboard or ChArUco board (OpenCV's calibrateCamera).

Each view's board is found and its corners refined; the camera is solved on every view, and a view
whose reprojection error stands out (more than REJECT_FACTOR times the median of the views, and
above REJECT_FLOOR_PX) is set aside and the camera solved again, one view at a time, while enough
remain. What comes back says how well each view fits and where in the image the board was seen: a
calibration only holds where the corners covered the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vision.camera import CameraModel
from vision.errors import CalibrationError

MIN_VIEWS = 5  # fewer cannot pin down the four intrinsics and five distortion terms with any margin
MIN_CORNERS = 6  # a ChArUco view with fewer is partial beyond use
REJECT_FACTOR = 3.0
REJECT_FLOOR_PX = 0.5  # a view under this fits well whatever the others do
COVERAGE_GRID = (8, 6)  # cells across and down the image whose share with corners in them is the coverage
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)


def chessboard_corners(image: np.ndarray, pattern: tuple[int, int], name: str) -> np.ndarray:
    """A chessboard's inner corners, refined to subpixel, row by row (N x 2); CalibrationError if not found."""
    found, corners = cv2.findChessboardCorners(
        image, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        raise CalibrationError(f"{name}: no chessboard of {pattern[0]}x{pattern[1]} inner corners found")
    return cv2.cornerSubPix(image, corners, (5, 5), (-1, -1), SUBPIX).reshape(-1, 2).astype(np.float32)


@dataclass(frozen=True)
class Board:
    """`kind` chessboard (`squares` columns x rows, inner corners one fewer each way) or charuco (with
    `marker_mm` markers of `dictionary`)."""

    kind: str
    squares: tuple[int, int]
    square_mm: float
    marker_mm: float = 0.0
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.kind not in ("chessboard", "charuco"):
            raise CalibrationError(f"board kind {self.kind!r}: expected chessboard or charuco")
        if min(self.squares) < 3 or self.square_mm <= 0:
            raise CalibrationError(
                f"a board needs at least 3x3 squares of a positive size, got {self.squares} of {self.square_mm:g} mm"
            )
        if self.kind == "charuco" and not 0 < self.marker_mm < self.square_mm:
            raise CalibrationError(
                f"a ChArUco marker must be smaller than its square, got {self.marker_mm:g} in {self.square_mm:g} mm"
            )

    @property
    def centre_mm(self) -> np.ndarray:
        """The middle of the pattern in the board's own coordinates (those of `detect`'s object points)."""
        inner = (np.array(self.squares) - 2) / 2 if self.kind == "chessboard" else np.array(self.squares) / 2
        return np.array([*(inner * self.square_mm), 0.0])

    def charuco(self) -> cv2.aruco.CharucoBoard:
        """OpenCV's ChArUco board of these squares and markers: its origin the outer corner at the first
        square, x along the columns, y along the rows, z into the board."""
        return cv2.aruco.CharucoBoard(
            self.squares,
            self.square_mm,
            self.marker_mm,
            cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary)),
        )

    def detect(self, image: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        """The corners found: (object points N x 3 in mm, image points N x 2); CalibrationError if none."""
        if self.kind == "chessboard":
            pattern = (self.squares[0] - 1, self.squares[1] - 1)
            pixels = chessboard_corners(image, pattern, name)
            xs, ys = np.meshgrid(np.arange(pattern[0]) * self.square_mm, np.arange(pattern[1]) * self.square_mm)
            return np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1).astype(np.float32), pixels
        board = self.charuco()
        corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(image)
        if ids is None or len(ids) < MIN_CORNERS:
            raise CalibrationError(
                f"{name}: no ChArUco board found ({0 if ids is None else len(ids)} corners, at least {MIN_CORNERS} "
                "needed)"
            )
        return np.asarray(board.getChessboardCorners())[np.asarray(ids, dtype=np.intp).ravel()].astype(
            np.float32
        ), corners.reshape(-1, 2).astype(np.float32)


@dataclass(frozen=True)
class View:
    name: str
    objects: np.ndarray
    pixels: np.ndarray


@dataclass(frozen=True)
class ViewFit:
    name: str
    rms_px: float
    corners: int
    used: bool
    why: str = ""  # why it was set aside


@dataclass(frozen=True)
class CameraCalibration:
    camera: CameraModel
    rms_px: float  # over the views used
    views: tuple[ViewFit, ...]
    coverage_cells: np.ndarray  # corners of the used views per cell (rows x columns of COVERAGE_GRID)

    @property
    def coverage(self) -> float:
        """The share of the image's cells with a corner of a used view in them."""
        return float(np.count_nonzero(self.coverage_cells)) / self.coverage_cells.size


def _rms_px(view: View, rvec: np.ndarray, tvec: np.ndarray, matrix: np.ndarray, dist: np.ndarray) -> float:
    projected, _ = cv2.projectPoints(view.objects, rvec, tvec, matrix, dist)
    return float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - view.pixels) ** 2, axis=1))))


def _fit(views: list[View], image_size: tuple[int, int]) -> tuple[float, np.ndarray, np.ndarray, list[float]]:
    rms, matrix, dist, rvecs, tvecs = cv2.calibrateCamera(
        [v.objects for v in views], [v.pixels for v in views], image_size, None, None
    )
    return (
        float(rms),
        matrix,
        dist.ravel(),
        [_rms_px(v, r, t, matrix, dist) for v, r, t in zip(views, rvecs, tvecs, strict=True)],
    )


def calibrate(views: list[View], image_size: tuple[int, int], pixel_size_um: float | None = None) -> CameraCalibration:
    """Solve the camera on `views`, setting aside the views that stand out, while MIN_VIEWS remain."""
    if len(views) < MIN_VIEWS:
        raise CalibrationError(
            f"{len(views)} views with the board found; at least {MIN_VIEWS} are needed "
            "(tilted ones, over the whole image)"
        )
    used, set_aside = list(views), []
    while True:
        rms, matrix, dist, per_view = _fit(used, image_size)
        median = float(np.median(per_view))
        worst = int(np.argmax(per_view))
        if per_view[worst] <= max(REJECT_FACTOR * median, REJECT_FLOOR_PX) or len(used) <= MIN_VIEWS:
            break
        set_aside.append(
            (used.pop(worst), f"{per_view[worst]:.2f} px, over {REJECT_FACTOR:g} x the median {median:.2f} px")
        )
    fits = [ViewFit(v.name, r, len(v.pixels), True) for v, r in zip(used, per_view, strict=True)]
    for view, why in set_aside:
        projected = _reprojection_rms(view, matrix, dist)
        fits.append(ViewFit(view.name, projected, len(view.pixels), False, why))
    order = {v.name: k for k, v in enumerate(views)}
    return CameraCalibration(
        CameraModel(image_size, matrix, dist, pixel_size_um),
        rms,
        tuple(sorted(fits, key=lambda f: order[f.name])),
        coverage_cells(used, image_size),
    )


def _reprojection_rms(view: View, matrix: np.ndarray, dist: np.ndarray) -> float:
    """How a set-aside view fits the camera solved without it (its own pose solved)."""
    ok, rvec, tvec = cv2.solvePnP(view.objects, view.pixels, matrix, dist)
    if not ok:
        return float("inf")
    return _rms_px(view, rvec, tvec, matrix, dist)


def coverage_cells(views: list[View], image_size: tuple[int, int]) -> np.ndarray:
    columns, rows = COVERAGE_GRID
    cells = np.zeros((rows, columns), dtype=int)
    for view in views:
        c = np.clip((view.pixels[:, 0] / image_size[0] * columns).astype(int), 0, columns - 1)
        r = np.clip((view.pixels[:, 1] / image_size[1] * rows).astype(int), 0, rows - 1)
        np.add.at(cells, (r, c), 1)
    return cells


def coverage_picture(views: list[View], result: CameraCalibration) -> np.ndarray:
    """A BGR picture of where the corners were seen: the cells with corners shaded, each used view's corners
    in green, those set aside in red."""
    width, height = result.camera.image_size
    picture = np.full((height, width, 3), 40, np.uint8)
    used = {f.name for f in result.views if f.used}
    cells = result.coverage_cells
    columns, rows = COVERAGE_GRID
    for r in range(rows):
        for c in range(columns):
            if cells[r, c]:
                cv2.rectangle(
                    picture,
                    (c * width // columns, r * height // rows),
                    ((c + 1) * width // columns - 1, (r + 1) * height // rows - 1),
                    (70, 70, 70),
                    thickness=-1,
                )
    for view in views:
        colour = (60, 200, 60) if view.name in used else (40, 40, 220)
        for x, y in view.pixels:
            cv2.circle(picture, (int(round(x)), int(round(y))), 3, colour, thickness=-1)
    cv2.putText(
        picture,
        f"coverage {100 * result.coverage:.0f} % of {columns}x{rows} cells; green used, red set aside",
        (20, 40),
        cv2.FONT_HERSHEY_SIMPLEX,
        1.0,
        (230, 230, 230),
        2,
    )
    return picture
