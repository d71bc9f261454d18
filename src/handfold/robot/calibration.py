"""Camera-to-robot calibration: camera pixels -> the robot's XY plane, by a least-squares affine fit.

The paper maps a chosen pixel to the robot's workspace "via a simple linear transform" fitted by
linear regression. For an overhead camera looking straight down at a flat table that map is exactly
affine on the table plane: robot_xy = A @ (u, v, 1). It is fitted from >= 4 correspondences, each a
pixel someone clicked on the gripper's fingertip while it touched the table at a known robot
position; the touches also give the table's height in the robot frame (`table_z`).

Points on top of the cloth are seen nearer the image centre than the table point below them would
be (parallax), so the map is exact only on the table; on a cloth heap h metres high, r metres from
the point under the camera, the error is about r * h / camera distance (4 mm for a 3 cm heap 10 cm
off centre at 0.70 m), well within a grasp's reach.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..checks import FieldError, field
from ..io import write_json_atomic

#: Fewest correspondences a calibration needs (3 fix an affine map exactly; a 4th gives a residual).
MIN_POINTS = 4
#: Correspondences whose pixels lie within this RMS distance (camera pixels) of one straight line are
#: collinear: the fit cannot tell how the map stretches across that line.
MIN_PIXEL_SPREAD = 3.0
#: The same for the robot points, in metres.
MIN_ROBOT_SPREAD = 0.003
CALIBRATION_FORMAT = "handfold.robot.calibration/1"


class CalibrationError(ValueError):
    """Calibration input that cannot give a trustworthy map (too few, collinear or bad points)."""


def _line_spread(points: np.ndarray) -> float:
    """RMS distance of 2-D points from their best-fitting straight line (0 when collinear)."""
    centred = points - points.mean(axis=0)
    return float(np.linalg.svd(centred, compute_uv=False)[-1] / math.sqrt(len(points)))


def _homogeneous(pixels: np.ndarray) -> np.ndarray:
    return np.concatenate([pixels, np.ones(pixels.shape[:-1] + (1,))], axis=-1)


@dataclass(frozen=True, eq=False)
class Calibration:
    """A fitted pixel -> robot map: robot (x, y) = `matrix` @ (u, v, 1), metres; the table at `table_z`.

    `pixels` (N, 2, camera pixels) and `robot_points` (N, 3, metres) are the correspondences it was
    fitted from, kept so the residuals can be reported and the fit repeated.
    """

    matrix: np.ndarray  # (2, 3)
    table_z: float  # height of the table surface in the robot frame, metres
    pixels: np.ndarray  # (N, 2)
    robot_points: np.ndarray  # (N, 3)

    def pixel_to_robot(self, pixels) -> np.ndarray:
        """Camera pixels (..., 2) -> robot XY (..., 2) in metres, on the table plane."""
        px = np.asarray(pixels, dtype=np.float64)
        if px.shape[-1:] != (2,) or not np.all(np.isfinite(px)):
            raise ValueError(f"pixels must be finite (u, v) pairs, got {px.tolist()}")
        return _homogeneous(px) @ self.matrix.T

    def robot_to_pixel(self, points) -> np.ndarray:
        """Robot XY (..., 2) or XYZ (..., 3; z ignored) in metres -> camera pixels (..., 2)."""
        xy = np.asarray(points, dtype=np.float64)[..., :2]
        linear, offset = self.matrix[:, :2], self.matrix[:, 2]
        return np.linalg.solve(linear, (xy - offset).reshape(-1, 2).T).T.reshape(xy.shape)

    @property
    def residuals_mm(self) -> np.ndarray:
        """Per correspondence: distance (mm) between its robot XY and where the map sends its pixel."""
        return 1000.0 * np.linalg.norm(self.pixel_to_robot(self.pixels) - self.robot_points[:, :2], axis=1)

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_mm ** 2)))

    @property
    def max_mm(self) -> float:
        return float(self.residuals_mm.max())

    @property
    def mm_per_pixel(self) -> float:
        """Scale of the map: millimetres on the table per camera pixel (geometric mean of the axes)."""
        return 1000.0 * math.sqrt(abs(np.linalg.det(self.matrix[:, :2])))

    def to_dict(self) -> dict:
        return {
            "format": CALIBRATION_FORMAT,
            "matrix": self.matrix.tolist(),
            "table_z": self.table_z,
            "pixels": self.pixels.tolist(),
            "robot_points": self.robot_points.tolist(),
            "residuals_mm": self.residuals_mm.tolist(),
            "rms_mm": self.rms_mm,
            "max_mm": self.max_mm,
        }

    @staticmethod
    def from_dict(data: dict) -> "Calibration":
        """Rebuild a calibration from `to_dict`'s output (residuals are recomputed, not trusted)."""
        if not isinstance(data, dict):
            raise CalibrationError(f"a calibration is a JSON object ({{...}}), got {type(data).__name__}")
        if data.get("format") != CALIBRATION_FORMAT:
            raise CalibrationError(f"not a handfold calibration: format {data.get('format')!r}, "
                                   f"expected {CALIBRATION_FORMAT!r}")
        missing = {"matrix", "table_z", "pixels", "robot_points"} - set(data)
        if missing:
            raise CalibrationError(f"the calibration lacks {sorted(missing)}")
        try:
            table_z = field(data, "table_z", "the calibration")
        except FieldError as err:
            raise CalibrationError(str(err)) from None
        matrix = _number_array(data["matrix"], "matrix", (2, 3))
        pixels = _number_array(data["pixels"], "pixels", (None, 2))
        robot = _number_array(data["robot_points"], "robot_points", (None, 3))
        if abs(np.linalg.det(matrix[:, :2])) < 1e-12:
            raise CalibrationError("the stored calibration matrix is singular")
        if len(pixels) != len(robot):
            raise CalibrationError(f"{len(pixels)} pixels but {len(robot)} robot points stored")
        return Calibration(matrix, table_z, pixels, robot)

    def save(self, path: str | Path) -> Path:
        """Write the calibration as JSON, atomically."""
        return write_json_atomic(path, self.to_dict(), indent=2)

    @staticmethod
    def load(path: str | Path) -> "Calibration":
        """Read a calibration written by `save`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no calibration file at {path}")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise CalibrationError(f"{path} is not valid JSON: {err}") from err
        return Calibration.from_dict(data)


def _number_array(value, name: str, shape: tuple[int | None, int]) -> np.ndarray:
    """A stored list of lists as a finite float array of `shape` (None: any length), or CalibrationError."""
    def numbers_only(v) -> bool:
        if isinstance(v, list):
            return all(numbers_only(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if not isinstance(value, list) or not numbers_only(value):
        raise CalibrationError(f"the calibration's {name} must be a list of lists of numbers")
    try:
        array = np.asarray(value, dtype=np.float64)
    except ValueError:
        raise CalibrationError(f"the calibration's {name} has rows of different lengths") from None
    rows, cols = shape
    if array.ndim != 2 or array.shape[1] != cols or (rows is not None and array.shape[0] != rows):
        raise CalibrationError(f"the calibration's {name} must have shape ({rows or 'N'}, {cols}), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise CalibrationError(f"the calibration's {name} holds non-finite values")
    return array


def fit_calibration(pixels, robot_points, table_z: float | None = None,
                    max_residual_mm: float | None = None) -> Calibration:
    """Least-squares affine map from clicked pixels (N, 2) to robot points (N, 2 or 3, metres).

    With (N, 3) robot points (the fingertip touching the table), `table_z` defaults to their median
    height; with (N, 2) it must be given. Refuses (CalibrationError) fewer than MIN_POINTS points,
    non-finite values, collinear pixels or robot points, and, with `max_residual_mm`, a fit whose
    worst point lies further off (a mis-clicked point), naming that point.
    """
    px = np.asarray(pixels, dtype=np.float64)
    robot = np.asarray(robot_points, dtype=np.float64)
    if px.ndim != 2 or px.shape[1] != 2:
        raise CalibrationError(f"pixels must have shape (N, 2), got {px.shape}")
    if robot.ndim != 2 or robot.shape[1] not in (2, 3) or len(robot) != len(px):
        raise CalibrationError(f"robot points must have shape ({len(px)}, 2) or ({len(px)}, 3), got {robot.shape}")
    if len(px) < MIN_POINTS:
        raise CalibrationError(f"a calibration needs at least {MIN_POINTS} correspondences, got {len(px)}")
    if not (np.all(np.isfinite(px)) and np.all(np.isfinite(robot))):
        bad = sorted(set(np.flatnonzero(~np.isfinite(px).all(1))) | set(np.flatnonzero(~np.isfinite(robot).all(1))))
        raise CalibrationError(f"correspondences {bad} hold non-finite values")
    if robot.shape[1] == 2:
        if table_z is None:
            raise CalibrationError("with 2-D robot points, give table_z (the table's height in the robot frame)")
        robot = np.concatenate([robot, np.full((len(robot), 1), float(table_z))], axis=1)
    z = float(np.median(robot[:, 2])) if table_z is None else float(table_z)
    spread_px = _line_spread(px)
    if spread_px < MIN_PIXEL_SPREAD:
        raise CalibrationError(
            f"the {len(px)} clicked pixels are collinear (RMS {spread_px:.2f} px from one straight line, "
            f"need >= {MIN_PIXEL_SPREAD} px): spread the points over the workspace, not along a line")
    spread_m = _line_spread(robot[:, :2])
    if spread_m < MIN_ROBOT_SPREAD:
        raise CalibrationError(
            f"the {len(px)} robot points are collinear (RMS {spread_m * 1000:.2f} mm from one straight line, "
            f"need >= {MIN_ROBOT_SPREAD * 1000:.0f} mm): touch points spread over the table")
    solution, *_ = np.linalg.lstsq(_homogeneous(px), robot[:, :2], rcond=None)
    calibration = Calibration(solution.T.copy(), z, px.copy(), robot.copy())
    if max_residual_mm is not None:
        worst = int(np.argmax(calibration.residuals_mm))
        if calibration.residuals_mm[worst] > max_residual_mm:
            raise CalibrationError(
                f"correspondence {worst} (pixel {px[worst].round(1).tolist()} -> robot "
                f"{robot[worst].round(4).tolist()} m) lies {calibration.residuals_mm[worst]:.1f} mm off the fit "
                f"(limit {max_residual_mm} mm): re-click or re-measure it")
    return calibration
