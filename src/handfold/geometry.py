"""The geometry every stage shares: the overhead camera, the 64x64 observation, the grasp width.

Three things are measured the same way from recording to robot, so they live here once, below the
cloth world, the recordings, the dataset, the policies and the robot (NumPy and OpenCV only):

- `PinholeCamera`: an overhead pinhole camera looking straight down at the table, `distance`
  metres above the point (`x`, `y`) and turned by `yaw`: camera pixels (u, v) <-> table points.
  The cloth world's `Camera` renders through one; a recording's `camera.json` describes one.
- `ObservationGeometry`: how camera pixels map into the network's 64x64 observation (the
  workspace crop), and on to table points and metres per observation pixel.
- `paper_grasp_width`: the paper's grasp-width rule on a top-down cloth mask, used by the
  demonstrator, the learned policies, the Gymnasium environment and the robot loop alike, so that
  what is demonstrated is what is executed.

Points are (x, y) = (column, row), as camera pixels are (u, v); pixel centres sit at integers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import cv2
import numpy as np

if TYPE_CHECKING:  # the observation type lives with the dataset, which imports this module
    from .dataset.observation import Observation

#: Side of the square observation the network sees (64x64, as the paper).
OBSERVATION_SIZE = 64
#: Default IR threshold (uint8 intensity) separating cloth from table, as the paper's code.
IR_THRESHOLD = 30
#: The paper's two grasp widths (metres): a top-layer pinch and a wide, all-layer grasp.
NARROW_GRASP = 0.007
WIDE_GRASP = 0.03
#: The paper's "within a small pixel threshold of the mask edge": 10 px of its 300 px, 40 cm crop.
EDGE_DISTANCE = 0.40 * 10 / 300


@dataclass(frozen=True)
class PinholeCamera:
    """An overhead pinhole camera: intrinsics in pixels, its pose over the table in metres.

    The optical centre sits `distance` metres above the table point (`x`, `y`) and looks straight
    down; `yaw` (radians) turns the image about the vertical axis. `table_size` is the side of the
    square workspace table centred at the origin, which fixes the workspace crop.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distance: float
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    table_size: float = 0.40

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "distance", "table_size"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if int(self.width) < 1 or int(self.height) < 1:
            raise ValueError(f"the image must be at least 1x1 pixels, got {self.width}x{self.height}")

    @property
    def pinhole(self) -> "PinholeCamera":
        """Itself: the pinhole model of a camera that is one."""
        return self

    @property
    def image_size(self) -> tuple[int, int]:
        """(height, width) in camera pixels."""
        return int(self.height), int(self.width)

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3): rows are the camera's axes in world coordinates (x right, y down, z into the table)."""
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[cy, sy, 0.0], [sy, -cy, 0.0], [0.0, 0.0, -1.0]])

    @property
    def position(self) -> np.ndarray:
        """The optical centre in world coordinates (metres)."""
        return np.array([self.x, self.y, self.distance])

    @property
    def intrinsics(self) -> np.ndarray:
        """The 3x3 intrinsic matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) in metres -> (..., 3) of (u, v) camera pixels and depth (m)."""
        pts = np.asarray(points, dtype=np.float64)
        cam = (pts - self.position) @ self.rotation.T
        z = cam[..., 2]
        if np.any(z <= 1e-6):
            raise ValueError("a point lies at or above the camera; cannot project it")
        u = self.fx * cam[..., 0] / z + self.cx
        v = self.fy * cam[..., 1] / z + self.cy
        return np.stack([u, v, z], axis=-1)

    def pixel_to_table(self, pixels: np.ndarray, height: float | np.ndarray = 0.0) -> np.ndarray:
        """Camera pixels (..., 2) -> world (..., 3) on the horizontal plane `height` m above the table."""
        px = np.asarray(pixels, dtype=np.float64)
        if px.shape[-1] != 2:
            raise ValueError(f"pixels must have a last dimension of 2 (u, v), got shape {px.shape}")
        if not np.all(np.isfinite(px)):
            raise ValueError(f"pixel coordinates must be finite, got {px.tolist()}")
        z = self.distance - np.asarray(height, dtype=np.float64)
        xc = (px[..., 0] - self.cx) * z / self.fx
        yc = (px[..., 1] - self.cy) * z / self.fy
        cam = np.stack([xc, yc, np.broadcast_to(z, xc.shape)], axis=-1)
        return cam @ self.rotation + self.position

    def table_to_pixel(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) or table points (..., 2, taken at height 0) -> camera pixels (..., 2)."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.shape[-1] == 2:
            pts = np.concatenate([pts, np.zeros(pts.shape[:-1] + (1,))], axis=-1)
        return self.project(pts)[..., :2]

    def table_square(self) -> tuple[int, int, int]:
        """(u0, v0, size): the square of camera pixels that holds the table, for cropping."""
        h = self.table_size / 2
        corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
        uv = self.table_to_pixel(corners)
        u0, v0 = np.floor(uv.min(axis=0)).astype(int)
        u1, v1 = np.ceil(uv.max(axis=0)).astype(int)
        size = int(max(u1 - u0, v1 - v0))
        height, width = self.image_size
        if u0 < 0 or v0 < 0 or u0 + size > width or v0 + size > height:
            raise ValueError(
                f"the table does not fit in the {width}x{height} image (crop {u0},{v0} size {size}); "
                "move the camera back or widen its field of view"
            )
        return int(u0), int(v0), size


class CameraModel(Protocol):
    """What the observation needs of a camera: its pinhole model, workspace square and IR threshold.

    The cloth world's `handfold.world.Camera` and a recording's `handfold.recording.CameraInfo`
    both are one (a recording may store a workspace square other than the pinhole's own).
    """

    @property
    def pinhole(self) -> PinholeCamera: ...

    @property
    def ir_threshold(self) -> int: ...

    @property
    def workspace(self) -> tuple[int, int, int]: ...


@dataclass(frozen=True)
class ObservationGeometry:
    """How camera pixels map into the 64x64 observation: the workspace crop and the camera height.

    `crop` = (u0, v0, size) in camera pixels; `distance` = camera to table (metres, along the optical
    axis of the overhead camera); `fx` = the camera's focal length in pixels, which with the crop
    gives metres per observation pixel (needed for the grasp width; None where only pixels are
    mapped). Pixel centres sit at integer coordinates in both images.
    """

    crop: tuple[int, int, int]
    distance: float
    ir_threshold: int = IR_THRESHOLD
    size: int = OBSERVATION_SIZE
    fx: float | None = None

    def __post_init__(self) -> None:
        if len(self.crop) != 3 or int(self.crop[2]) <= 0:
            raise ValueError(f"crop must be (u0, v0, size) with size > 0, got {self.crop}")
        if not (math.isfinite(self.distance) and self.distance > 0):
            raise ValueError(f"distance must be a positive number of metres, got {self.distance}")
        if self.size <= 0:
            raise ValueError(f"size must be positive, got {self.size}")
        if self.fx is not None and not (math.isfinite(self.fx) and self.fx > 0):
            raise ValueError(f"fx must be a positive number of pixels, got {self.fx}")
        object.__setattr__(self, "crop", tuple(int(v) for v in self.crop))

    @staticmethod
    def of(camera: CameraModel, size: int = OBSERVATION_SIZE) -> "ObservationGeometry":
        """The observation geometry of a camera (the cloth world's, or a recording's `CameraInfo`)."""
        pinhole = camera.pinhole
        return ObservationGeometry(tuple(camera.workspace), float(pinhole.distance),
                                   int(camera.ir_threshold), size, float(pinhole.fx))

    @property
    def scale(self) -> float:
        """Observation pixels per camera pixel."""
        return self.size / self.crop[2]

    @property
    def pixel_size(self) -> float:
        """Metres on the table per observation pixel (at the table's plane)."""
        if self.fx is None:
            raise ValueError("this ObservationGeometry has no focal length (fx): "
                             "make it with ObservationGeometry.of(camera)")
        return self.crop[2] / self.size * self.distance / self.fx

    def to_observation(self, uv) -> np.ndarray:
        """Camera pixels (..., 2) -> observation pixels (..., 2), continuous (not rounded)."""
        uv = np.asarray(uv, dtype=np.float64)
        origin = np.array(self.crop[:2], dtype=np.float64)
        return (uv - origin + 0.5) * self.scale - 0.5

    def to_camera(self, xy) -> np.ndarray:
        """Observation pixels (..., 2) -> camera pixels (..., 2): the inverse of `to_observation`."""
        xy = np.asarray(xy, dtype=np.float64)
        origin = np.array(self.crop[:2], dtype=np.float64)
        return (xy + 0.5) / self.scale - 0.5 + origin

    def to_table(self, xy, camera: CameraModel, observation: "Observation | None" = None) -> np.ndarray:
        """Observation pixels (..., 2) -> table points (..., 2) in metres, through `camera`.

        With `observation`, the ray meets the cloth's surface at the observed height (what a robot
        reaching for that pixel touches); without, the table plane.
        """
        xy = np.asarray(xy, dtype=np.float64)
        height = 0.0
        if observation is not None:
            idx = np.clip(np.rint(xy).astype(int), 0, self.size - 1)
            height = observation.height_m[idx[..., 1], idx[..., 0]]
        return camera.pinhole.pixel_to_table(self.to_camera(xy), height)[..., :2]

    def grasp_width(self, mask: np.ndarray, pick_xy, place_xy) -> float:
        """The paper's grasp width for a pick and place in observation pixels (x, y) on the
        observation's cloth `mask` (`paper_grasp_width` at this geometry's metres per pixel)."""
        pick = np.rint(np.asarray(pick_xy, dtype=np.float64)).astype(int)
        place = np.rint(np.asarray(place_xy, dtype=np.float64)).astype(int)
        return paper_grasp_width(mask, (int(pick[1]), int(pick[0])), (int(place[1]), int(place[0])),
                                 self.pixel_size)


def paper_grasp_width(mask: np.ndarray, pick_rc: tuple[int, int], place_rc: tuple[int, int],
                      pixel_size: float) -> float:
    """The paper's grasp-width heuristic on a top-down cloth mask (rows, columns; metres/pixel).

    Wide when the pick is within ~1.3 cm of the mask's edge (grasping all layers from the edge in,
    as folding needs) or when the place lands on the cloth; a narrow top-layer pinch otherwise
    (smoothing a wrinkle without dragging the layers below).
    """
    mask = np.asarray(mask, dtype=bool)
    h, w = mask.shape
    for name, (r, c) in (("pick", pick_rc), ("place", place_rc)):
        if not (0 <= r < h and 0 <= c < w):
            raise ValueError(f"{name} pixel {(r, c)} lies outside the {h}x{w} mask")
    inside = cv2.distanceTransform(np.pad(mask, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
    near_edge = mask[pick_rc] and inside[pick_rc] * pixel_size <= EDGE_DISTANCE
    return WIDE_GRASP if (near_edge or mask[place_rc]) else NARROW_GRASP
