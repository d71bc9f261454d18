"""The demonstration scene seen by the world's overhead camera: table, cloth and a rendered hand.

The table and the cloth come from `handfold.world.Camera.render` (the same camera, the same images
the cloth world gives a policy). The hand is rendered by MuJoCo (headless, EGL) from a MuJoCo
camera built from the same intrinsics and pose, then composed in by depth: a hand pixel wins where
it is nearer the camera than the cloth or table. The hand casts a soft shadow on the scene along the
world's light direction, and shows up in depth and IR like skin does to a RealSense.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import cv2
import numpy as np

from ..world.camera import LIGHT_DIRECTION, Camera, Frame
from .hand import HandKinematics, HandPose, HandStyle, hand_mjcf

#: IR intensity of skin (the L515 sees skin a little darker than fleece).
SKIN_IR = 120.0
#: How much light the hand's shadow takes away from the scene.
SHADOW_STRENGTH = 0.42
_FAR = 2.9


def mujoco_camera_xml(camera: Camera, name: str = "overhead") -> str:
    """A MuJoCo <camera> with the world camera's pose and (square-pixel, centred) intrinsics."""
    c = camera.config
    h, w = camera.image_size
    if abs(c.fx - c.fy) > 1e-6 or abs(c.cx - (w - 1) / 2) > 1e-6 or abs(c.cy - (h - 1) / 2) > 1e-6:
        raise ValueError("the hand renderer needs square pixels and a centred principal point "
                         f"(fx=fy, cx=(W-1)/2, cy=(H-1)/2); got fx={c.fx} fy={c.fy} cx={c.cx} cy={c.cy}")
    fovy = math.degrees(2 * math.atan(h / 2 / c.fy))
    x_axis = camera.rotation[0]
    up = -camera.rotation[1]
    pos = " ".join(f"{v:.6g}" for v in camera.position)
    axes = " ".join(f"{v:.6g}" for v in (*x_axis, *up))
    return f'<camera name="{name}" pos="{pos}" xyaxes="{axes}" fovy="{fovy:.6g}"/>'


def _light_xml() -> str:
    d = -LIGHT_DIRECTION
    return (f'<light directional="true" dir="{d[0]:.4f} {d[1]:.4f} {d[2]:.4f}" diffuse="0.62 0.62 0.62" '
            'specular="0.1 0.1 0.1" castshadow="false"/>')


@dataclass(frozen=True)
class HandView:
    """The hand as the camera sees it: colour, depth (m, inf where no hand) and its pixel mask."""

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray


class HandRenderer:
    """Renders one hand style from the world camera with MuJoCo (EGL, no screen needed)."""

    def __init__(self, camera: Camera, style: HandStyle) -> None:
        import mujoco

        self.camera = camera
        self.style = style
        h, w = camera.image_size
        xml = hand_mjcf(style, mujoco_camera_xml(camera), _light_xml())
        xml = xml.replace("<visual>", f'<visual><global offwidth="{w}" offheight="{h}"/>', 1)
        try:
            self.model = mujoco.MjModel.from_xml_string(xml)
            self.renderer = mujoco.Renderer(self.model, h, w)
        except Exception as err:  # MuJoCo raises plain exceptions for a missing GL
            raise RuntimeError(
                "MuJoCo could not open an offscreen OpenGL context; the synthetic videos need EGL "
                f"(Mesa's libEGL works without a GPU; MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {err}"
            ) from err
        self.data = mujoco.MjData(self.model)
        self.kinematics = HandKinematics(style)
        self.kinematics.model = self.model  # same bodies and joints; this one has the camera too
        arm = {self.model.geom(n).id for n in ("forearm", "sleeve")
               if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, n) >= 0}
        self._hand_geoms = np.array([g for g in range(self.model.ngeom) if g not in arm])

    def close(self) -> None:
        self.renderer.close()

    def render(self, pose: HandPose, position: np.ndarray, quat: np.ndarray) -> HandView:
        """The hand in `pose` with its wrist at `position` (world, m) turned by `quat` (w, x, y, z)."""
        self.kinematics.set_pose(self.data, pose, position, quat)
        r = self.renderer
        r.update_scene(self.data, camera="overhead")
        rgb = r.render().copy()
        r.enable_depth_rendering()
        r.update_scene(self.data, camera="overhead")
        depth = r.render().copy()
        r.disable_depth_rendering()
        mask = depth < _FAR
        depth = np.where(mask, depth, np.inf).astype(np.float32)
        return HandView(rgb=rgb, depth=depth, mask=mask)

    def visibility(self) -> int:
        """After a render: 2 if the whole hand (palm and fingers, not the forearm) is in the image,
        1 if part of it is, 0 if none (ground truth for the detection benchmark)."""
        h, w = self.camera.image_size
        keep = self._hand_geoms
        uvz = self.camera.project(self.data.geom_xpos[keep])
        r = self.camera.config.fx * self.model.geom_rbound[keep] / uvz[:, 2]
        fully = (uvz[:, 0] - r >= 0) & (uvz[:, 0] + r <= w - 1) & (uvz[:, 1] - r >= 0) & (uvz[:, 1] + r <= h - 1)
        partly = (uvz[:, 0] + r >= 0) & (uvz[:, 0] - r <= w - 1) & (uvz[:, 1] + r >= 0) & (uvz[:, 1] - r <= h - 1)
        return 2 if fully.all() else (1 if partly.any() else 0)

    def site(self, name: str) -> np.ndarray:
        """World position of a hand site after the last render (e.g. "index_tip")."""
        return self.data.site(name).xpos.copy()


def hand_shadow(camera: Camera, hand: HandView, scene_depth: np.ndarray, blur_px: float) -> np.ndarray:
    """Soft shadow (0 none .. 1 full) the hand throws on the scene along the world's light direction."""
    h, w = hand.mask.shape
    shadow = np.zeros((h, w), dtype=np.float32)
    vs, us = np.nonzero(hand.mask)
    if us.size == 0:
        return shadow
    z = hand.depth[vs, us].astype(np.float64)
    points = camera.pixel_to_table(np.stack([us, vs], axis=1).astype(np.float64), camera.height_from_depth(z))
    below = camera.height_from_depth(scene_depth[vs, us]).astype(np.float64)
    drop = np.maximum(points[:, 2] - below, 0.0) / LIGHT_DIRECTION[2]
    ground = points - drop[:, None] * LIGHT_DIRECTION[None, :]
    ground[:, 2] = below
    uv = np.round(camera.project(ground)[:, :2]).astype(int)
    keep = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    shadow[uv[keep, 1], uv[keep, 0]] = 1.0
    k = max(3, int(2 * round(blur_px) + 1))
    shadow = cv2.morphologyEx(shadow, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    return cv2.GaussianBlur(shadow, (k, k), blur_px / 2)


def compose(camera: Camera, scene: Frame, hand: HandView | None) -> Frame:
    """The scene with the hand in it: nearer hand pixels replace the scene's, its shadow darkens the rest."""
    if hand is None:
        return scene
    front = hand.mask & (hand.depth < scene.depth)
    shadow = hand_shadow(camera, hand, scene.depth, blur_px=max(2.0, camera.config.image_width / 160))
    rgb = scene.rgb.astype(np.float32) * (1.0 - SHADOW_STRENGTH * shadow)[..., None]
    rgb[front] = hand.rgb[front]
    depth = np.where(front, hand.depth, scene.depth).astype(np.float32)
    ir = scene.ir.astype(np.float32)
    ir[front] = SKIN_IR * (0.8 + 0.2 * hand.rgb[front].mean(axis=1) / 255.0)
    side = np.where(front, np.int8(-1), scene.side).astype(np.int8)
    return Frame(depth=depth, ir=np.clip(ir, 0, 255).astype(np.uint8),
                 rgb=np.clip(np.round(rgb), 0, 255).astype(np.uint8), side=side)
