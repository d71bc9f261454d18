"""The overhead RGB-D-IR camera: a pinhole camera (`handfold.geometry`) that renders the cloth.

The camera looks straight down at the table. Its frame has x along the image's columns, y along
its rows (downwards in the image) and z along the optical axis (downwards in the world). Depth is
the distance along that axis, as a RealSense reports it.

Rendering rasterises the cloth's triangle mesh (its top surface, half a thickness above the
particles) over the table plane with a z-buffer, then composes three images: depth (metres),
an IR-like intensity (cloth bright, table dark, with noise, as the paper masks cloth by an IR
threshold) and RGB (a two-sided cloth with Lambert shading on a foam table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..geometry import IR_THRESHOLD, PinholeCamera
from .config import CameraConfig, TableConfig

#: IR intensity threshold that separates cloth (bright) from table (dark), as the paper's code.
IR_CLOTH_THRESHOLD = IR_THRESHOLD

TABLE_RGB = np.array([176.0, 184.0, 190.0])  # light grey foam
BENCH_RGB = np.array([92.0, 84.0, 76.0])  # the bench around the workspace
CLOTH_FRONT_RGB = np.array([196.0, 38.0, 44.0])  # red polar fleece, like the paper's
CLOTH_BACK_RGB = np.array([232.0, 150.0, 120.0])  # its paler back side
LIGHT_DIRECTION = np.array([0.35, -0.25, 0.90]) / np.linalg.norm([0.35, -0.25, 0.90])


@dataclass(frozen=True)
class Frame:
    """One camera frame: depth in metres, IR intensity (uint8), RGB (uint8), cloth side per pixel."""

    depth: np.ndarray  # (H, W) float32, metres along the optical axis
    ir: np.ndarray  # (H, W) uint8
    rgb: np.ndarray  # (H, W, 3) uint8
    side: np.ndarray  # (H, W) int8: 0 table, 1 cloth front, 2 cloth back


@njit(cache=True)
def _rasterize(uvz, faces, normals, depth, side, shade, light):
    """Z-buffer the triangles `faces` of projected vertices `uvz` (u, v, depth) into the images."""
    h, w = depth.shape
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ua, va, za = uvz[a, 0], uvz[a, 1], uvz[a, 2]
        ub, vb, zb = uvz[b, 0], uvz[b, 1], uvz[b, 2]
        uc, vc, zc = uvz[c, 0], uvz[c, 1], uvz[c, 2]
        area = (ub - ua) * (vc - va) - (uc - ua) * (vb - va)
        if abs(area) < 1e-12:
            continue
        facing = 1 if area < 0 else 2  # the image v axis runs along -y, which mirrors the winding
        u0 = max(int(math.floor(min(ua, min(ub, uc)))), 0)
        u1 = min(int(math.ceil(max(ua, max(ub, uc)))), w - 1)
        v0 = max(int(math.floor(min(va, min(vb, vc)))), 0)
        v1 = min(int(math.ceil(max(va, max(vb, vc)))), h - 1)
        for v in range(v0, v1 + 1):
            for u in range(u0, u1 + 1):
                l0 = ((ub - u) * (vc - v) - (uc - u) * (vb - v)) / area
                l1 = ((uc - u) * (va - v) - (ua - u) * (vc - v)) / area
                l2 = 1.0 - l0 - l1
                if l0 < 0.0 or l1 < 0.0 or l2 < 0.0:
                    continue
                inv = l0 / za + l1 / zb + l2 / zc
                z = 1.0 / inv
                if z < depth[v, u]:
                    depth[v, u] = z
                    side[v, u] = facing
                    nx = l0 * normals[a, 0] + l1 * normals[b, 0] + l2 * normals[c, 0]
                    ny = l0 * normals[a, 1] + l1 * normals[b, 1] + l2 * normals[c, 1]
                    nz = l0 * normals[a, 2] + l1 * normals[b, 2] + l2 * normals[c, 2]
                    norm = math.sqrt(nx * nx + ny * ny + nz * nz) + 1e-12
                    if nz < 0:
                        norm = -norm
                    shade[v, u] = max(0.0, (nx * light[0] + ny * light[1] + nz * light[2]) / norm)


def grid_faces(grid_shape: tuple[int, int]) -> np.ndarray:
    """Two triangles per grid cell, counter-clockwise seen from +z on the rest cloth."""
    ny, nx = grid_shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals of a triangle mesh."""
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], fn)
    return normals / (np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12)


class Camera:
    """The cloth world's overhead camera: a `handfold.geometry.PinholeCamera` (pixel <-> table)
    with sensor noise and depth units, which renders the cloth."""

    #: IR threshold of the cloth mask (a `handfold.geometry.CameraModel`).
    ir_threshold = IR_CLOTH_THRESHOLD

    def __init__(self, config: CameraConfig | None = None, table: TableConfig | None = None) -> None:
        self.config = config or CameraConfig()
        self.table = table or TableConfig()
        c = self.config
        #: the camera's pinhole model: all pixel <-> table geometry goes through it
        self.pinhole = PinholeCamera(width=c.image_width, height=c.image_height, fx=c.fx, fy=c.fy, cx=c.cx,
                                     cy=c.cy, distance=c.distance, x=c.x, y=c.y, yaw=c.yaw,
                                     table_size=self.table.size)
        # rows: camera axes expressed in world coordinates
        self.rotation = self.pinhole.rotation
        self.position = self.pinhole.position
        self.intrinsics = self.pinhole.intrinsics
        self._on_table = self._table_pixels()

    @property
    def image_size(self) -> tuple[int, int]:
        """(height, width) in camera pixels."""
        return self.pinhole.image_size

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) in metres -> (..., 3) of (u, v) camera pixels and depth (m)."""
        return self.pinhole.project(points)

    def pixel_to_table(self, pixels: np.ndarray, height: float | np.ndarray = 0.0) -> np.ndarray:
        """Camera pixels (..., 2) -> world (..., 3) on the horizontal plane `height` m above the table."""
        return self.pinhole.pixel_to_table(pixels, height)

    def table_to_pixel(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) or table points (..., 2, taken at height 0) -> camera pixels (..., 2)."""
        return self.pinhole.table_to_pixel(points)

    def workspace_crop(self) -> tuple[int, int, int]:
        """(u0, v0, size): the square of camera pixels that holds the table, for cropping."""
        return self.pinhole.table_square()

    @property
    def workspace(self) -> tuple[int, int, int]:
        """The workspace square (u0, v0, size), as a `handfold.geometry.CameraModel` gives it."""
        return self.pinhole.table_square()

    def crop(self, image: np.ndarray) -> np.ndarray:
        """Cut the workspace square out of a full camera image."""
        u0, v0, size = self.workspace_crop()
        return image[v0 : v0 + size, u0 : u0 + size]

    def depth_to_uint16(self, depth: np.ndarray) -> np.ndarray:
        """Metres -> the uint16 units a recording stores (0 = no reading)."""
        d = np.asarray(depth, dtype=np.float64)
        units = np.where(np.isfinite(d) & (d > 0), np.round(d / self.config.depth_scale), 0)
        return np.clip(units, 0, 65535).astype(np.uint16)

    def uint16_to_depth(self, units: np.ndarray) -> np.ndarray:
        """uint16 depth units -> metres, with NaN where the sensor had no reading (0)."""
        d = np.asarray(units).astype(np.float32) * np.float32(self.config.depth_scale)
        d[np.asarray(units) == 0] = np.nan
        return d

    def height_from_depth(self, depth: np.ndarray) -> np.ndarray:
        """Depth image (m) -> height above the table (m), valid for this overhead camera."""
        return self.config.distance - np.asarray(depth, dtype=np.float32)

    def _table_pixels(self) -> np.ndarray:
        """Boolean image: which pixels see the workspace table (not the bench)."""
        height, width = self.image_size
        vv, uu = np.mgrid[0:height, 0:width]
        pts = self.pixel_to_table(np.stack([uu, vv], axis=-1).astype(np.float64))
        return (np.abs(pts[..., 0]) <= self.table.half) & (np.abs(pts[..., 1]) <= self.table.half)

    def render(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        rng: np.random.Generator | None = None,
        surface_offset: float = 0.0,
    ) -> Frame:
        """Render a cloth mesh (world vertices, metres) lying on the table.

        `surface_offset` lifts the rendered surface above the vertices (half a cloth thickness puts
        it on the top of the fabric). With `rng`, depth and IR get the configured sensor noise.
        """
        height, width = self.image_size
        verts = np.asarray(vertices, dtype=np.float64).copy()
        verts[:, 2] += surface_offset
        uvz = self.project(verts)
        # pixel centres sit at integer coordinates
        depth = np.full((height, width), self.config.distance, dtype=np.float64)
        side = np.zeros((height, width), dtype=np.int8)
        shade = np.zeros((height, width), dtype=np.float64)
        normals = vertex_normals(verts, faces)
        _rasterize(uvz, faces, normals, depth, side, shade, LIGHT_DIRECTION)
        return self._compose(depth, side, shade, rng)

    def _compose(self, depth, side, shade, rng) -> Frame:
        cloth = side > 0
        on_table = self._on_table
        lit = 0.45 + 0.55 * shade
        rgb = np.where(on_table[..., None], TABLE_RGB, BENCH_RGB) * np.ones(depth.shape + (1,))
        front = side == 1
        back = side == 2
        rgb[front] = CLOTH_FRONT_RGB * lit[front, None]
        rgb[back] = CLOTH_BACK_RGB * lit[back, None]
        ir = np.where(cloth, 150.0 + 80.0 * shade, np.where(on_table, 14.0, 8.0))
        depth = depth.astype(np.float32)
        if rng is not None:
            if self.config.depth_noise > 0:
                depth = depth + rng.normal(0.0, self.config.depth_noise, depth.shape).astype(np.float32)
            if self.config.ir_noise > 0:
                ir = ir + rng.normal(0.0, self.config.ir_noise, ir.shape)
            rgb = rgb + rng.normal(0.0, 2.0, rgb.shape)
        return Frame(
            depth=depth,
            ir=np.clip(np.round(ir), 0, 255).astype(np.uint8),
            rgb=np.clip(np.round(rgb), 0, 255).astype(np.uint8),
            side=side,
        )


def cloth_mask(ir: np.ndarray, threshold: int = IR_CLOTH_THRESHOLD) -> np.ndarray:
    """Boolean cloth mask from an IR image: the cloth reflects far more than the foam table."""
    ir = np.asarray(ir)
    if ir.ndim != 2:
        raise ValueError(f"ir must be a 2-D image, got shape {ir.shape}")
    return ir > threshold
