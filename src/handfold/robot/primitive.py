"""The paper's pick-and-place motion primitive as an explicit, checked plan of waypoints.

"The robot moves to a pose directly above the grasp pose, rotates its wrist so the grasp direction
is perpendicular to the action vector, moves down until it senses a cartesian contact, and then
grasps. We then execute the action by raising the gripper, moving in a straight line to the pose
above the drop point, descending a small amount, and releasing the gripper."

`plan_pick_and_place` turns a pick, a place (robot XY, metres) and a grasp width into that sequence,
one `Waypoint` per robot call, each with its pose (fingertip position, wrist yaw), the gripper
opening after it, the speed of the motion into it and the reason for it. `check_plan` refuses a
plan with any waypoint outside the configured `Workspace` box or over its speed limits, naming the
waypoint; `describe` prints a plan for a dry run.

Poses are in the robot's base frame: z up, the gripper pointing straight down, the wrist yaw the
angle (radians, about z from the robot's x axis) of the direction in which the fingers close.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..geometry import NARROW_GRASP, WIDE_GRASP

#: Waypoint motions: a straight-line move, a guarded descent that stops at the first contact, or a
#: gripper action with the arm standing still.
MOVE, DESCEND, GRIPPER = "move", "descend until contact", "gripper"
MOTIONS = (MOVE, DESCEND, GRIPPER)


class UnsafePlanError(ValueError):
    """A plan with a waypoint outside the workspace box or over a speed or gripper limit."""


@dataclass(frozen=True)
class PrimitiveConfig:
    """Heights (metres above the table), speeds (m/s, peak tool speed) and widths of the primitive.

    The carry height clears the highest cloth under the straight line (`clearance`, from the depth
    camera) by `lift_clearance`, and is at least `min_carry_height`: a low carry lands a fold as well
    as the world's own arc, a high one drags the cloth (docs/design.md, section 9). The pose "above
    the pick" is at the carry height too, so the slow guarded descent starts just above the cloth.
    """

    min_carry_height: float = 0.04
    lift_clearance: float = 0.03
    place_descent: float = 0.02  # "descending a small amount" before releasing
    contact_overshoot: float = 0.005  # the guarded descent aims this far below the table
    travel_speed: float = 0.25
    carry_speed: float = 0.20
    vertical_speed: float = 0.10  # lift, descent before release, retreat
    contact_speed: float = 0.02  # the guarded descent: slow, so contact stops it gently
    retreat_height: float = 0.10  # where the arm waits after releasing
    closed_width: float = 0.0  # commanded opening when closing on the cloth
    home_yaw: float = 0.0  # wrist yaw the arm arrives with, before turning for the grasp

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"PrimitiveConfig.{name} must be a finite number, got {value!r}")
        for name in ("retreat_height", "min_carry_height", "travel_speed", "carry_speed", "vertical_speed",
                     "contact_speed"):
            if getattr(self, name) <= 0:
                raise ValueError(f"PrimitiveConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("lift_clearance", "contact_overshoot", "closed_width"):
            if getattr(self, name) < 0:
                raise ValueError(f"PrimitiveConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 <= self.place_descent < self.min_carry_height:
            raise ValueError(f"place_descent must lie in [0, min_carry_height = {self.min_carry_height}) m, "
                             f"got {self.place_descent}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Waypoint:
    """One robot call of a plan: move (or descend, or work the gripper) to this state.

    `position` is the fingertip centre in the robot frame (metres); for a gripper waypoint it is
    where the arm is expected to stand (after a guarded descent the arm actually stands at the
    contact, which lies above the descent's target). `gripper` is the finger opening (metres) once
    the waypoint is reached; `speed` the peak tool speed of the motion into it (m/s, 0 for gripper
    waypoints).
    """

    name: str
    motion: str
    position: tuple[float, float, float]
    yaw: float
    gripper: float
    speed: float
    reason: str

    def __post_init__(self) -> None:
        if self.motion not in MOTIONS:
            raise ValueError(f"waypoint {self.name!r}: motion must be one of {MOTIONS}, got {self.motion!r}")
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Plan:
    """A pick-and-place as waypoints, with the action it carries out (robot frame, metres)."""

    pick: tuple[float, float]
    place: tuple[float, float]
    grasp_width: float
    yaw: float  # wrist yaw of the grasp, radians
    waypoints: tuple[Waypoint, ...]

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) waypoint positions, metres."""
        return np.array([w.position for w in self.waypoints])

    def to_dict(self) -> dict:
        return {"pick": list(self.pick), "place": list(self.place), "grasp_width": self.grasp_width,
                "yaw": self.yaw, "waypoints": [w.to_dict() for w in self.waypoints]}

    def describe(self) -> str:
        """The plan as a table, one line per waypoint: what a dry run prints."""
        lines = [f"pick ({self.pick[0]:+.3f}, {self.pick[1]:+.3f}) m -> place ({self.place[0]:+.3f}, "
                 f"{self.place[1]:+.3f}) m, grasp {self.grasp_width * 1000:.0f} mm, wrist yaw "
                 f"{math.degrees(self.yaw):+.1f} deg",
                 f"{'#':>2}  {'waypoint':<18} {'motion':<22} {'x':>7} {'y':>7} {'z':>7}  {'yaw':>6}  "
                 f"{'grip':>5}  {'speed':>5}  reason",
                 f"{'':>2}  {'':<18} {'':<22} {'(m)':>7} {'(m)':>7} {'(m)':>7}  {'(deg)':>6}  "
                 f"{'(mm)':>5}  {'(m/s)':>5}"]
        for i, w in enumerate(self.waypoints):
            x, y, z = w.position
            lines.append(f"{i:>2}  {w.name:<18} {w.motion:<22} {x:+7.3f} {y:+7.3f} {z:+7.3f}  "
                         f"{math.degrees(w.yaw):+6.1f}  {w.gripper * 1000:5.1f}  {w.speed:5.3f}  {w.reason}")
        return "\n".join(lines)


@dataclass(frozen=True)
class Workspace:
    """The box (robot frame, metres) every waypoint must lie in, and the motion limits.

    The box is convex, so the straight-line moves between waypoints inside it stay inside too.
    """

    low: tuple[float, float, float]
    high: tuple[float, float, float]
    max_speed: float = 0.25  # m/s: the collaborative reduced speed of ISO/TS 15066 practice
    max_contact_speed: float = 0.05  # m/s, guarded descents
    max_gripper: float = 0.085  # m, the widest finger opening
    max_yaw: float = math.pi  # |wrist yaw| limit, radians

    def __post_init__(self) -> None:
        low, high = np.asarray(self.low, float), np.asarray(self.high, float)
        if low.shape != (3,) or high.shape != (3,) or not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(f"a workspace needs finite 3-D corners, got low {self.low} high {self.high}")
        if np.any(high <= low):
            raise ValueError(f"workspace high {self.high} must exceed low {self.low} on every axis")
        for name in ("max_speed", "max_contact_speed", "max_gripper", "max_yaw"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Workspace.{name} must be > 0, got {getattr(self, name)!r}")
        object.__setattr__(self, "low", tuple(float(v) for v in low))
        object.__setattr__(self, "high", tuple(float(v) for v in high))

    def contains(self, point) -> bool:
        p = np.asarray(point, dtype=np.float64)
        return bool(np.all(np.isfinite(p)) and np.all(p >= self.low) and np.all(p <= self.high))

    def violations(self, waypoint: Waypoint) -> list[str]:
        """What is wrong with one waypoint, in words (empty when it is safe)."""
        out = []
        p = np.asarray(waypoint.position)
        if not np.all(np.isfinite(p)):
            return [f"position {p.tolist()} is not finite"]
        for axis, value, lo, hi in zip("xyz", p, self.low, self.high):
            if value < lo:
                out.append(f"{axis} = {value:+.3f} m < {lo:+.3f} m")
            elif value > hi:
                out.append(f"{axis} = {value:+.3f} m > {hi:+.3f} m")
        if out:
            out = [f"outside the workspace box ({', '.join(out)})"]
        limit = self.max_contact_speed if waypoint.motion == DESCEND else self.max_speed
        if waypoint.motion != GRIPPER and not (0 < waypoint.speed <= limit):
            out.append(f"speed {waypoint.speed} m/s outside (0, {limit}] m/s")
        if not 0 <= waypoint.gripper <= self.max_gripper:
            out.append(f"gripper opening {waypoint.gripper * 1000:.1f} mm outside "
                       f"[0, {self.max_gripper * 1000:.0f}] mm")
        if not (math.isfinite(waypoint.yaw) and abs(waypoint.yaw) <= self.max_yaw):
            out.append(f"wrist yaw {waypoint.yaw} rad beyond +-{self.max_yaw:.3f} rad")
        return out

    def to_dict(self) -> dict:
        return asdict(self)


def check_plan(plan: Plan, workspace: Workspace) -> Plan:
    """Return `plan` if every waypoint is safe in `workspace`; else raise UnsafePlanError naming it."""
    for i, waypoint in enumerate(plan.waypoints):
        problems = workspace.violations(waypoint)
        if problems:
            x, y, z = waypoint.position
            raise UnsafePlanError(f"plan refused: waypoint {i} {waypoint.name!r} at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m: "
                                  + "; ".join(problems))
    return plan


def dry_run(plan: Plan, workspace: Workspace) -> str:
    """Check `plan` (raising UnsafePlanError if unsafe) and return its description; nothing moves."""
    check_plan(plan, workspace)
    return plan.describe() + "\nsafety: every waypoint inside the workspace box and limits (dry run, nothing moved)"


def grasp_yaw(pick, place, home_yaw: float = 0.0) -> float:
    """Wrist yaw (radians, in (-pi/2, pi/2]) whose closing direction is perpendicular to pick -> place.

    A two-finger gripper is symmetric under a half turn, so of the two perpendicular directions the
    one in (-pi/2, pi/2] is taken: every action then closes the fingers the same way relative to its
    action vector, as the paper wants. A zero-length action keeps `home_yaw`.
    """
    d = np.asarray(place, dtype=np.float64)[:2] - np.asarray(pick, dtype=np.float64)[:2]
    if float(np.hypot(*d)) < 1e-9:
        return float(home_yaw)
    yaw = math.atan2(d[1], d[0]) + math.pi / 2
    while yaw > math.pi / 2:
        yaw -= math.pi
    while yaw <= -math.pi / 2:
        yaw += math.pi
    return yaw


def _grasp_reason(width: float) -> str:
    if width >= 0.75 * WIDE_GRASP:
        return (f"open {width * 1000:.0f} mm: a wide grasp takes every layer (the pick is near the mask edge "
                "or the place is on the cloth: folding)")
    if width <= 1.5 * NARROW_GRASP:
        return f"open {width * 1000:.0f} mm: a narrow pinch takes the top layer only (smoothing)"
    return f"open {width * 1000:.0f} mm"


def plan_pick_and_place(pick, place, grasp_width: float, *, table_z: float = 0.0, clearance: float = 0.0,
                        config: PrimitiveConfig | None = None, workspace: Workspace | None = None) -> Plan:
    """The paper's primitive from `pick` to `place` (robot XY, metres) with fingers `grasp_width` apart.

    `table_z` is the table's height in the robot frame (from the calibration); `clearance` the
    height (m above the table) of the highest cloth under the carry, from the depth camera. With
    `workspace`, the plan is checked and UnsafePlanError raised for a waypoint outside it.
    """
    config = config or PrimitiveConfig()
    pick = np.asarray(pick, dtype=np.float64).reshape(-1)[:2]
    place = np.asarray(place, dtype=np.float64).reshape(-1)[:2]
    for name, xy in (("pick", pick), ("place", place)):
        if xy.shape != (2,) or not np.all(np.isfinite(xy)):
            raise ValueError(f"{name} must be two finite robot coordinates (x, y) in metres, got {xy.tolist()}")
    if not (isinstance(grasp_width, (int, float)) and math.isfinite(grasp_width) and grasp_width > 0):
        raise ValueError(f"grasp_width must be a positive number of metres, got {grasp_width!r}")
    if not (math.isfinite(clearance) and clearance >= 0):
        raise ValueError(f"clearance must be a height >= 0 m above the table, got {clearance!r}")
    yaw = grasp_yaw(pick, place, config.home_yaw)
    carry = table_z + max(config.min_carry_height, clearance + config.lift_clearance)
    retreat = max(table_z + config.retreat_height, carry)
    release = carry - config.place_descent
    px, py = float(pick[0]), float(pick[1])
    qx, qy = float(place[0]), float(place[1])
    width, closed = float(grasp_width), float(config.closed_width)
    contact = table_z - config.contact_overshoot
    waypoints = (
        Waypoint("above pick", MOVE, (px, py, carry), config.home_yaw, width, config.travel_speed,
                 f"move above the pick; {_grasp_reason(width)}"),
        Waypoint("turn wrist", MOVE, (px, py, carry), yaw, width, config.travel_speed,
                 f"fingers close at {math.degrees(yaw):+.0f} deg, perpendicular to the action vector"),
        Waypoint("descend to contact", DESCEND, (px, py, contact), yaw, width, config.contact_speed,
                 "move down until the fingertips touch the cloth (or the table)"),
        Waypoint("close", GRIPPER, (px, py, contact), yaw, closed, 0.0, "grasp the cloth at the contact"),
        Waypoint("lift", MOVE, (px, py, carry), yaw, closed, config.vertical_speed,
                 f"raise the gripper {config.lift_clearance * 1000:.0f} mm over the highest cloth under the "
                 f"carry ({clearance * 1000:.0f} mm)"),
        Waypoint("above place", MOVE, (qx, qy, carry), yaw, closed, config.carry_speed,
                 "move in a straight line to above the drop point"),
        Waypoint("descend", MOVE, (qx, qy, release), yaw, closed, config.vertical_speed,
                 f"descend {config.place_descent * 1000:.0f} mm before releasing"),
        Waypoint("open", GRIPPER, (qx, qy, release), yaw, width, 0.0, "release the cloth"),
        Waypoint("retreat", MOVE, (qx, qy, retreat), yaw, width, config.vertical_speed,
                 "move up, clear of the cloth, so the camera sees it"),
    )
    plan = Plan((px, py), (qx, qy), width, yaw, waypoints)
    return check_plan(plan, workspace) if workspace is not None else plan
