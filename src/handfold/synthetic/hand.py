"""A procedural articulated human hand for MuJoCo: geometry, joints, open and pinch poses.

The hand is built in its own frame: the wrist at the origin, the fingers along +x, the back of the
hand towards +z and, for a right hand, the thumb towards +y (a left hand mirrors y). Every body
keeps the hand frame's orientation; bones are capsules given by their end points and joints are
hinges with explicit axes, so mirroring a hand is a matter of flipping y and the hinge axes.

Proportions follow an adult hand (knuckle positions and phalanx lengths in docs/design.md section 2):
a palm ellipsoid, three phalanges per finger, an opposable thumb with a two-hinge CMC joint, a
forearm and an optional sleeve. The pinch pose is solved by inverse kinematics so that the thumb
and index fingertips touch; the point where they meet is the grasp point the choreography puts on
the cloth.

For the tracker's posture test (`handfold.synthetic.gestures`) the hand also makes postures that
are not pinches (`fist_pose`, `thumbs_up_pose`, `pointing_pose`, `open_palm_pose`) and two more
pinches that hold cloth (`cloth_pinch_pose`: the pads a cloth's thickness apart;
`lateral_pinch_pose`: the thumb against the side of the index). The demonstrations use none of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

#: Skin tones (linear RGB, 0-1), light to dark.
SKIN_TONES = {
    "light": (0.93, 0.76, 0.65),
    "medium": (0.88, 0.70, 0.58),
    "tan": (0.76, 0.57, 0.43),
    "brown": (0.58, 0.41, 0.30),
    "dark": (0.42, 0.29, 0.21),
}
SLEEVE_COLOURS = ((0.16, 0.22, 0.38), (0.30, 0.30, 0.32), (0.55, 0.60, 0.48), (0.20, 0.20, 0.22))

#: Finger name -> (knuckle x, y in metres from the wrist, phalanx lengths, proximal radius).
FINGERS = {
    "index": ((0.090, 0.0255), (0.039, 0.023, 0.019), 0.0088),
    "middle": ((0.094, 0.0075), (0.044, 0.027, 0.020), 0.0090),
    "ring": ((0.090, -0.0105), (0.041, 0.026, 0.019), 0.0085),
    "little": ((0.082, -0.0275), (0.032, 0.019, 0.017), 0.0076),
}
THUMB_BONES = (0.044, 0.032, 0.026)
THUMB_RADIUS = 0.0105
THUMB_BASE = np.array([0.014, 0.021, -0.008])
THUMB_DIRECTION = np.array([0.62, 0.62, -0.30]) / np.linalg.norm([0.62, 0.62, -0.30])
#: How much thinner each phalanx is than the one before it.
TAPER = (1.0, 0.9, 0.82)
PHALANGES = ("1", "2", "3")


def _thumb_axes() -> tuple[np.ndarray, np.ndarray]:
    """The thumb's two bending axes: across the palm (flexion) and about the palm normal (swing)."""
    flex = np.cross(THUMB_DIRECTION, [0.0, 0.0, -1.0])
    return flex / np.linalg.norm(flex), np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class HandStyle:
    """How one rendered hand looks: side, size, skin and sleeve."""

    right: bool = True
    scale: float = 1.0
    skin: tuple[float, float, float] = SKIN_TONES["medium"]
    sleeve: tuple[float, float, float] | None = SLEEVE_COLOURS[0]

    def __post_init__(self) -> None:
        if not 0.7 <= self.scale <= 1.3:
            raise ValueError(f"hand scale must lie in [0.7, 1.3], got {self.scale}")

    @staticmethod
    def random(rng: np.random.Generator) -> "HandStyle":
        """A random person: right-handed 85% of the time, any skin tone, a sleeve half the time."""
        tones = list(SKIN_TONES.values())
        sleeve = SLEEVE_COLOURS[int(rng.integers(len(SLEEVE_COLOURS)))] if rng.random() < 0.5 else None
        return HandStyle(right=bool(rng.random() < 0.85), scale=float(rng.uniform(0.92, 1.08)),
                         skin=tones[int(rng.integers(len(tones)))], sleeve=sleeve)

    def to_dict(self) -> dict:
        return {"right": self.right, "scale": self.scale, "skin": list(self.skin),
                "sleeve": None if self.sleeve is None else list(self.sleeve)}


def joint_names() -> list[str]:
    """Every hinge of the hand, in the order the MJCF declares them."""
    names = []
    for finger in FINGERS:
        names += [f"{finger}_mcp_flex", f"{finger}_mcp_abd", f"{finger}_pip", f"{finger}_dip"]
    names += ["thumb_cmc_flex", "thumb_cmc_swing", "thumb_mcp", "thumb_ip"]
    return names


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def hand_mjcf(style: HandStyle, camera_xml: str = "", light_xml: str = "") -> str:
    """The MJCF text of a hand (free-floating root body "hand") plus optional camera and lights."""
    s = style.scale
    mirror = np.array([1.0, 1.0 if style.right else -1.0, 1.0])

    def pos(v) -> str:
        return _fmt(np.asarray(v, dtype=float) * s * mirror)

    def axis(v) -> str:
        # a hinge axis is a pseudo-vector: mirroring y flips it and negates the angle, so
        # -M a keeps "positive angle = flexion" for both hands
        a = np.asarray(v, dtype=float) * mirror
        return _fmt(a if style.right else -a)

    def chain(name: str, base, direction, lengths, radius: float, joints: list[str]) -> str:
        """Three nested phalanx bodies from `base` along `direction`, fingertip site on the last."""
        direction = np.asarray(direction, dtype=float)
        inner = ""
        for k in reversed(range(3)):
            r = radius * TAPER[k] * s
            bone = direction * lengths[k]
            tip = f'<site name="{name}_tip" pos="{pos(bone)}" size="{r:.5f}"/>' if k == 2 else ""
            where = base if k == 0 else direction * lengths[k - 1]
            inner = (f'<body name="{name}_{PHALANGES[k]}" pos="{pos(where)}">{joints[k]}'
                     f'<geom type="capsule" fromto="0 0 0 {pos(bone)}" size="{r:.5f}"/>{tip}{inner}</body>')
        return inner

    fingers_xml = [
        chain(name, (kx, ky, 0.0), (1.0, 0.0, 0.0), lengths, radius,
              [f'<joint name="{name}_mcp_flex" axis="{axis((0, 1, 0))}" range="-0.4 1.7"/>'
               f'<joint name="{name}_mcp_abd" axis="{axis((0, 0, 1))}" range="-0.5 0.5"/>',
               f'<joint name="{name}_pip" axis="{axis((0, 1, 0))}" range="0 1.9"/>',
               f'<joint name="{name}_dip" axis="{axis((0, 1, 0))}" range="0 1.4"/>'])
        for name, ((kx, ky), lengths, radius) in FINGERS.items()
    ]
    flex, swing = _thumb_axes()
    thumb = chain("thumb", THUMB_BASE, THUMB_DIRECTION, THUMB_BONES, THUMB_RADIUS,
                  [f'<joint name="thumb_cmc_flex" axis="{axis(flex)}" range="-0.6 1.2"/>'
                   f'<joint name="thumb_cmc_swing" axis="{axis(swing)}" range="-0.4 1.3"/>',
                   f'<joint name="thumb_mcp" axis="{axis(flex)}" range="-0.3 1.2"/>',
                   f'<joint name="thumb_ip" axis="{axis(flex)}" range="-0.3 1.4"/>'])

    sleeve = ""
    if style.sleeve is not None:
        sleeve = (f'<geom name="sleeve" type="capsule" material="sleeve" fromto="{pos((-0.11, 0, -0.004))} '
                  f'{pos((-0.45, 0, -0.02))}" size="{0.036 * s:.5f}"/>')
    skin = _fmt(style.skin) + " 1"
    sleeve_rgba = _fmt(style.sleeve or (0, 0, 0)) + " 1"
    return f"""<mujoco model="hand">
  <compiler angle="radian"/>
  <visual>
    <headlight ambient="0.30 0.30 0.30" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <quality offsamples="4"/>
    <map znear="0.01" zfar="3"/>
  </visual>
  <statistic extent="1" center="0 0 0.3"/>
  <default><geom contype="0" conaffinity="0" material="skin"/><site rgba="0 0 0 0"/></default>
  <asset>
    <material name="skin" rgba="{skin}" specular="0.15" shininess="0.25"/>
    <material name="sleeve" rgba="{sleeve_rgba}" specular="0.05" shininess="0.05"/>
  </asset>
  <worldbody>
    {light_xml}
    {camera_xml}
    <body name="hand">
      <freejoint name="root"/>
      <geom name="palm" type="ellipsoid" pos="{pos((0.050, 0.0, 0.0))}" size="{_fmt(np.array([0.050, 0.041, 0.0135]) * s)}"/>
      <geom name="heel" type="ellipsoid" pos="{pos((0.016, 0.004, -0.002))}" size="{_fmt(np.array([0.026, 0.034, 0.015]) * s)}"/>
      <geom name="thenar" type="ellipsoid" pos="{pos((0.030, 0.024, -0.009))}" size="{_fmt(np.array([0.026, 0.013, 0.012]) * s)}"/>
      <geom name="forearm" type="capsule" fromto="{pos((-0.01, 0, -0.002))} {pos((-0.30, 0, -0.012))}" size="{0.027 * s:.5f}"/>
      {sleeve}
      {''.join(fingers_xml)}
      {thumb}
    </body>
  </worldbody>
</mujoco>"""


@dataclass
class HandPose:
    """Joint angles (radians) by joint name; missing joints are 0."""

    angles: dict[str, float] = field(default_factory=dict)

    def vector(self, names: list[str]) -> np.ndarray:
        return np.array([self.angles.get(n, 0.0) for n in names])

    @staticmethod
    def blend(a: "HandPose", b: "HandPose", t: float) -> "HandPose":
        """Joint-space interpolation from `a` (t=0) to `b` (t=1), eased so it starts and ends gently."""
        t = float(np.clip(t, 0.0, 1.0))
        s = t * t * (3 - 2 * t)
        names = set(a.angles) | set(b.angles)
        return HandPose({n: (1 - s) * a.angles.get(n, 0.0) + s * b.angles.get(n, 0.0) for n in names})


def open_pose() -> HandPose:
    """A relaxed open hand reaching for the cloth: fingers nearly straight, slightly spread."""
    angles = {}
    for name, splay in zip(FINGERS, (0.10, 0.0, -0.09, -0.20)):
        angles.update({f"{name}_mcp_flex": 0.18, f"{name}_mcp_abd": splay, f"{name}_pip": 0.25, f"{name}_dip": 0.12})
    angles.update({"thumb_cmc_flex": 0.05, "thumb_cmc_swing": 0.0, "thumb_mcp": 0.12, "thumb_ip": 0.15})
    return HandPose(angles)


#: Index and thumb joints the pinch solver moves; the other fingers curl to a fixed tuck.
_PINCH_JOINTS = ("index_mcp_flex", "index_pip", "index_dip", "thumb_cmc_flex", "thumb_cmc_swing",
                 "thumb_mcp", "thumb_ip")
_PINCH_PRIOR = {"index_mcp_flex": 0.55, "index_pip": 0.75, "index_dip": 0.35, "index_mcp_abd": 0.0,
                "thumb_cmc_flex": 0.45, "thumb_cmc_swing": 0.55, "thumb_mcp": 0.25, "thumb_ip": 0.25}
#: How the fingers other than index and thumb tuck in a pinch: lighter than a fist, which MediaPipe
#: finds far less often (docs/design.md, section 2).
_TUCK = {"middle": (0.45, 0.02, 0.63, 0.33), "ring": (0.51, -0.06, 0.69, 0.36), "little": (0.57, -0.14, 0.72, 0.36)}


class HandKinematics:
    """Forward kinematics of one hand style (MuJoCo), for poses, pinch solving and placement."""

    def __init__(self, style: HandStyle) -> None:
        import mujoco

        self._mj = mujoco
        self.style = style
        self.model = mujoco.MjModel.from_xml_string(hand_mjcf(style))
        self.data = mujoco.MjData(self.model)
        self.names = joint_names()
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in self.names])
        self._ranges = np.array([self.model.joint(n).range for n in self.names])
        self._sites = {n: self.model.site(f"{n}_tip").id for n in ("index", "thumb")}
        self._radii = {n: float(self.model.site(f"{n}_tip").size[0]) for n in ("index", "thumb")}

    def set_pose(self, data, pose: HandPose, position=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Write the root pose and joint angles into `data` (joint limits enforced) and run kinematics."""
        q = np.clip(pose.vector(self.names), self._ranges[:, 0], self._ranges[:, 1])
        data.qpos[:3] = position
        data.qpos[3:7] = quat
        data.qpos[self._qadr] = q
        self._mj.mj_kinematics(self.model, data)
        self._mj.mj_camlight(self.model, data)

    def tips(self, pose: HandPose) -> tuple[np.ndarray, np.ndarray]:
        """Centres of the index and thumb fingertip caps, in the hand frame (metres)."""
        self.set_pose(self.data, pose)
        return self.data.site_xpos[self._sites["index"]].copy(), self.data.site_xpos[self._sites["thumb"]].copy()

    def grasp_point(self, pose: HandPose) -> np.ndarray:
        """Where the pads meet in a pinch (the midpoint of the two fingertip surfaces), hand frame."""
        index, thumb = self.tips(pose)
        ri, rt = self._radii["index"], self._radii["thumb"]
        gap = thumb - index
        d = float(np.linalg.norm(gap))
        if d < 1e-9:
            return index
        # the point between the two caps' surfaces, halfway across the remaining gap
        return index + gap / d * (ri + 0.5 * (d - ri - rt))

    def tip_gap(self, pose: HandPose) -> float:
        """Distance between the index and thumb fingertip surfaces (metres; 0 when they touch)."""
        index, thumb = self.tips(pose)
        return float(np.linalg.norm(thumb - index)) - self._radii["index"] - self._radii["thumb"]

    def solve_pinch(self, gap: float = 0.0) -> HandPose:
        """The pinch pose: index and thumb tips touching (or `gap` metres apart, a held cloth's
        thickness), near a natural prior, other fingers tucked."""
        from scipy.optimize import minimize

        base = dict(_PINCH_PRIOR)
        for name, (mcp, abd, pip, dip) in _TUCK.items():
            base.update({f"{name}_mcp_flex": mcp, f"{name}_mcp_abd": abd, f"{name}_pip": pip, f"{name}_dip": dip})
        prior = np.array([base[n] for n in _PINCH_JOINTS])
        bounds = [tuple(self._ranges[self.names.index(n)]) for n in _PINCH_JOINTS]

        def pose_of(x: np.ndarray) -> HandPose:
            return HandPose({**base, **dict(zip(_PINCH_JOINTS, x))})

        def cost(x: np.ndarray) -> float:
            return 1e4 * (self.tip_gap(pose_of(x)) - gap) ** 2 + 0.05 * float(np.sum((x - prior) ** 2))

        result = minimize(cost, prior, method="L-BFGS-B", bounds=bounds)
        pose = pose_of(result.x)
        miss = self.tip_gap(pose) - gap
        if abs(miss) > 0.002:
            raise RuntimeError(f"could not close the pinch: fingertips stay {(miss + gap) * 1000:.1f} mm apart")
        return pose

    def _phalanx(self, finger: str, phalanx: int) -> tuple[np.ndarray, np.ndarray, float]:
        """After `set_pose`: a phalanx's (1 proximal .. 3 distal) two ends and radius, hand frame."""
        start = self.data.body(f"{finger}_{phalanx}").xpos.copy()
        end = (self.data.body(f"{finger}_{phalanx + 1}").xpos if phalanx < 3 else self.data.site(f"{finger}_tip").xpos)
        radius = float(self.model.geom_size[self.model.body(f"{finger}_{phalanx}").geomadr[0], 0])
        return start, end.copy(), radius

    def phalanx_surface_point(self, pose: HandPose, fingers: tuple[str, ...], outward, along: float = 0.5,
                              phalanx: int = 2) -> np.ndarray:
        """Where a thumb tip resting on a phalanx (2: middle, 3: distal) of `fingers` has its centre
        (hand frame): the mean point `along` the phalanges, moved `outward` (made perpendicular to
        them) by the phalanx's radius plus the thumb tip's."""
        self.set_pose(self.data, pose)
        bones = [self._phalanx(f, phalanx) for f in fingers]
        starts, ends = np.array([b[0] for b in bones]), np.array([b[1] for b in bones])
        axis = (ends - starts).mean(axis=0)
        axis /= np.linalg.norm(axis)
        out = np.asarray(outward, dtype=float)
        out = out - np.dot(out, axis) * axis
        out /= np.linalg.norm(out)
        radius = float(np.mean([b[2] for b in bones]))
        return (starts + along * (ends - starts)).mean(axis=0) + out * (radius + self._radii["thumb"])

    def solve_thumb(self, base: HandPose, target: np.ndarray, prior: tuple[float, float, float, float]) -> HandPose:
        """`base` with the thumb's four joints solved (near `prior`) to put its tip cap's centre at
        `target` (hand frame); a RuntimeError when the thumb cannot get within 3 mm of it."""
        from scipy.optimize import minimize

        x0 = np.array(prior, dtype=float)
        bounds = [tuple(self._ranges[self.names.index(n)]) for n in _THUMB_JOINTS]
        target = np.asarray(target, dtype=float)

        def pose_of(x: np.ndarray) -> HandPose:
            return HandPose({**base.angles, **dict(zip(_THUMB_JOINTS, x))})

        def cost(x: np.ndarray) -> float:
            return 1e4 * float(np.sum((self.tips(pose_of(x))[1] - target) ** 2)) + 0.05 * float(np.sum((x - x0) ** 2))

        pose = pose_of(minimize(cost, x0, method="L-BFGS-B", bounds=bounds).x)
        miss = float(np.linalg.norm(self.tips(pose)[1] - target))
        if miss > 0.003:
            raise RuntimeError(f"the thumb cannot reach its place: {miss * 1000:.1f} mm short")
        return pose

    def side_grasp_point(self, pose: HandPose) -> np.ndarray:
        """Where a lateral pinch holds cloth (hand frame): halfway across the gap between the thumb
        tip's cap and the index's last phalanx, on the line from the cap's centre to the phalanx.
        Defined for any pose, so a hand closing into the lateral pinch moves this point smoothly."""
        self.set_pose(self.data, pose)
        thumb = self.data.site_xpos[self._sites["thumb"]].copy()
        start, end, radius = self._phalanx("index", 3)
        bone = end - start
        nearest = start + float(np.clip(np.dot(thumb - start, bone) / np.dot(bone, bone), 0.0, 1.0)) * bone
        gap = thumb - nearest
        d = float(np.linalg.norm(gap))
        if d < 1e-9:
            return nearest
        return nearest + gap / d * (radius + 0.5 * (d - radius - self._radii["thumb"]))


@lru_cache(maxsize=32)
def pinch_pose(style: HandStyle) -> HandPose:
    """The solved pinch pose of a hand style (cached: solving takes ~0.1 s)."""
    return HandKinematics(style).solve_pinch()


# --------------------------------------------------------------------------- gestures
# Postures a tracker must not take for a pinch (fist, thumbs-up, pointing, open palm) and pinches
# that hold cloth (pads a cloth's thickness apart, thumb against the side of the index), for the
# gesture clips of `handfold.synthetic.gestures`. Nothing of the demonstrations uses them.

#: The gap a pinch that holds cloth leaves between the pads: a fleece's thickness (metres).
CLOTH_GAP = 0.0025
#: A fist's curl (MCP flexion, PIP, DIP in radians; the joints' ranges stop at 1.7, 1.9 and 1.4).
FIST_CURL = (1.5, 1.75, 1.0)
#: The index in a lateral pinch (MCP, PIP, DIP flexion): bent further than in the pad pinch, so
#: that the thumb reaches the side of its last phalanx.
_LATERAL_INDEX = (0.8, 1.3, 0.35)
_THUMB_JOINTS = ("thumb_cmc_flex", "thumb_cmc_swing", "thumb_mcp", "thumb_ip")


def _finger_angles(fingers, curl: tuple[float, float, float], abduction: float = 0.0) -> dict[str, float]:
    mcp, pip, dip = curl
    angles: dict[str, float] = {}
    for name in fingers:
        angles.update({f"{name}_mcp_flex": mcp, f"{name}_mcp_abd": abduction, f"{name}_pip": pip,
                       f"{name}_dip": dip})
    return angles


def open_palm_pose() -> HandPose:
    """A flat open hand, fingers straight and spread, thumb out: the posture furthest from a pinch."""
    angles: dict[str, float] = {}
    for name, splay in zip(FINGERS, (0.22, 0.04, -0.14, -0.32)):
        angles.update({f"{name}_mcp_flex": 0.0, f"{name}_mcp_abd": splay, f"{name}_pip": 0.06, f"{name}_dip": 0.04})
    angles.update({"thumb_cmc_flex": -0.25, "thumb_cmc_swing": -0.35, "thumb_mcp": 0.05, "thumb_ip": 0.05})
    return HandPose(angles)


def thumbs_up_pose() -> HandPose:
    """The four fingers curled into a fist and the thumb straight out along the hand's thumb side."""
    angles = _finger_angles(FINGERS, FIST_CURL)
    angles.update({"thumb_cmc_flex": -0.45, "thumb_cmc_swing": -0.4, "thumb_mcp": 0.0, "thumb_ip": 0.0})
    return HandPose(angles)


@lru_cache(maxsize=32)
def fist_pose(style: HandStyle) -> HandPose:
    """A closed fist: every finger curled (`FIST_CURL`), the thumb wrapped across the middle phalanges
    of the index and middle fingers (solved, so its pad rests on them for any hand size)."""
    kin = HandKinematics(style)
    base = HandPose(_finger_angles(FINGERS, FIST_CURL))
    target = kin.phalanx_surface_point(base, ("index", "middle"), outward=(0.0, 0.0, -1.0))
    return kin.solve_thumb(base, target, prior=(0.7, 0.9, 0.5, 0.4))


@lru_cache(maxsize=32)
def pointing_pose(style: HandStyle) -> HandPose:
    """The index pointing straight, the other fingers curled, the thumb holding the middle finger down."""
    kin = HandKinematics(style)
    angles = _finger_angles(("middle", "ring", "little"), FIST_CURL)
    angles.update({"index_mcp_flex": 0.05, "index_mcp_abd": 0.03, "index_pip": 0.08, "index_dip": 0.05})
    base = HandPose(angles)
    target = kin.phalanx_surface_point(base, ("middle",), outward=(0.0, 0.0, -1.0))
    return kin.solve_thumb(base, target, prior=(0.7, 0.9, 0.5, 0.4))


@lru_cache(maxsize=32)
def cloth_pinch_pose(style: HandStyle, gap: float = CLOTH_GAP) -> HandPose:
    """A pinch that holds cloth: the demonstration pinch solved with the pads `gap` metres apart."""
    return HandKinematics(style).solve_pinch(gap)


@lru_cache(maxsize=32)
def lateral_pinch_pose(style: HandStyle) -> HandPose:
    """A pinch with the thumb's pad against the thumb side of the index's last phalanx (not its
    pad), the index bent (`_LATERAL_INDEX`) and the other fingers tucked as in the demonstration
    pinch; the cloth is held between them (`HandKinematics.side_grasp_point`)."""
    kin = HandKinematics(style)
    angles = {n: v for n, v in pinch_pose(style).angles.items() if not n.startswith("thumb")}
    mcp, pip, dip = _LATERAL_INDEX
    angles.update({"index_mcp_flex": mcp, "index_pip": pip, "index_dip": dip, "index_mcp_abd": 0.0})
    base = HandPose(angles)
    side = 1.0 if style.right else -1.0
    target = kin.phalanx_surface_point(base, ("index",), outward=(0.0, side, 0.0), along=0.5, phalanx=3)
    return kin.solve_thumb(base, target, prior=(-0.1, 0.6, 0.3, 0.3))


def hand_quaternion(yaw: float, pitch: float, roll: float = 0.0) -> np.ndarray:
    """Root orientation (w, x, y, z): fingers along heading `yaw`, tipped down by `pitch`, rolled by `roll`."""
    def q(axis, angle):
        return np.array([math.cos(angle / 2), *(np.asarray(axis) * math.sin(angle / 2))])

    def mul(a, b):
        w1, x1, y1, z1 = a
        w2, x2, y2, z2 = b
        return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])

    # yaw about world z, then pitch about the hand's y (positive tips the fingers down), then roll about x
    return mul(mul(q((0, 0, 1), yaw), q((0, 1, 0), pitch)), q((1, 0, 0), roll))


def rotation_matrix(quat: np.ndarray) -> np.ndarray:
    """3x3 rotation of a (w, x, y, z) quaternion."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
