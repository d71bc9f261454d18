"""The arm side: the `Robot` protocol a plan runs on, and a simulated arm in the cloth world.

`execute_plan` checks a plan against the workspace and makes one `Robot` call per waypoint.
`SimulatedArm` implements the protocol in a `ClothWorld`: a guarded descent stops where the
fingertips first touch the cloth's top surface (or the table) under them; closing takes the particles
the finger opening decides (`select_grasp`: a narrow pinch only the top layer, a wide grasp every
layer); while it holds them they follow the fingertips through the cloth physics along every move;
opening lets them go and the cloth settles. `SimulatedCamera` is the overhead camera a closed loop
observes through, and `simulate_clicks` the clicks a person would make to calibrate it.

The robot's base frame differs from the table's: `TablePose` says where the table lies in it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..world import ClothWorld, Frame
from ..world.actions import grasp_reach, min_jerk, select_grasp
from ..world.camera import Camera
from ..world.config import TableConfig
from ..world.physics import SimulationError
from .primitive import DESCEND, GRIPPER, MOVE, Plan, Workspace, check_plan

#: Peak speed of the simulated wrist's rotation, rad/s.
WRIST_SPEED = 1.5


class ContactError(RuntimeError):
    """A guarded descent reached its target without touching anything."""


@runtime_checkable
class Robot(Protocol):
    """The three calls a plan needs. Positions are the fingertip centre (TCP) in the robot's base
    frame, metres, z up; `yaw` (radians, about the base z axis) is the direction in which the
    fingers close, with the gripper pointing straight down; `speed` is the peak tool speed, m/s.

    To run plans on a real arm, write a small class with these methods around its driver:

    - `move_to`: a blocking Cartesian straight-line move of the TCP (for example `moveL` on a UR
      arm, a Cartesian motion generator on a Franka) to `position` with the tool pointing down and
      turned by `yaw`, at most `speed`.
    - `move_until_contact`: a blocking guarded move towards `position` that stops when the wrist's
      force/torque sensor (or the joint torques) report contact, for example ur_rtde's
      `moveUntilContact`; return the TCP position where it stopped, and raise if it reached
      `position` without contact (the table is lower than calibrated).
    - `set_gripper`: command the finger opening in metres and wait until the fingers stop (for a
      Robotiq 2F-85, a position command); closing on cloth stops on the fabric.

    Keep the arm's own protective limits (joint limits, protective stop, a reduced-speed mode) on:
    `check_plan` is a second line of defence, not the first. Measure `table_z` by touching the table
    during calibration, and try a plan with `dry_run` before the first real execution.
    """

    def move_to(self, position: np.ndarray, yaw: float, speed: float) -> None: ...

    def move_until_contact(self, position: np.ndarray, yaw: float, speed: float) -> np.ndarray: ...

    def set_gripper(self, width: float) -> None: ...


def execute_plan(plan: Plan, robot: Robot, workspace: Workspace) -> np.ndarray | None:
    """Check `plan` in `workspace` (UnsafePlanError if any waypoint is unsafe) and run it on `robot`.

    Each waypoint is one call: a move, a guarded descent or a gripper command; a moving waypoint
    whose gripper opening differs from the last one commanded is followed by a gripper command (the
    first waypoint opens the fingers to the grasp width). Returns where the descent touched (robot
    frame, metres), or None for a plan without a descent.
    """
    check_plan(plan, workspace)
    contact, gripper = None, None
    for w in plan.waypoints:
        if w.motion == MOVE:
            robot.move_to(np.array(w.position), w.yaw, w.speed)
        elif w.motion == DESCEND:
            contact = np.asarray(robot.move_until_contact(np.array(w.position), w.yaw, w.speed), dtype=np.float64)
        if w.motion == GRIPPER or w.gripper != gripper:
            robot.set_gripper(w.gripper)
            gripper = w.gripper
    return contact


@dataclass(frozen=True)
class TablePose:
    """Where the table's frame lies in the robot's base frame: origin (x, y, z) metres, turned by `yaw`.

    Both frames have z up; robot (x, y) = R(yaw) @ table (x, y) + (x, y), robot z = table z + `z`.
    The default puts the table's centre 50 cm in front of the robot and 5 cm below its base, with
    the table's +y axis pointing away from the robot.
    """

    x: float = 0.50
    y: float = 0.0
    z: float = -0.05
    yaw: float = -math.pi / 2

    @property
    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    def table_to_robot(self, points) -> np.ndarray:
        """Table points (..., 2) or (..., 3) -> the robot frame (same shape), metres."""
        p = np.asarray(points, dtype=np.float64)
        out = p.copy()
        out[..., :2] = p[..., :2] @ self.rotation.T + np.array([self.x, self.y])
        if p.shape[-1] == 3:
            out[..., 2] = p[..., 2] + self.z
        return out

    def robot_to_table(self, points) -> np.ndarray:
        """Robot-frame points (..., 2) or (..., 3) -> the table frame (same shape), metres."""
        p = np.asarray(points, dtype=np.float64)
        out = p.copy()
        out[..., :2] = (p[..., :2] - np.array([self.x, self.y])) @ self.rotation
        if p.shape[-1] == 3:
            out[..., 2] = p[..., 2] - self.z
        return out


def default_workspace(pose: TablePose, table: TableConfig, height: float = 0.20, margin: float = 0.01) -> Workspace:
    """The box over the table (plus `margin` around it, metres), from 1 cm below its surface to
    `height` above it, in the robot frame."""
    h = table.half + margin
    corners = pose.table_to_robot(np.array([[-h, -h], [h, -h], [h, h], [-h, h]]))
    low = (*corners.min(axis=0), pose.z - 0.01)
    high = (*corners.max(axis=0), pose.z + height)
    return Workspace(low, high)


def calibration_targets(pose: TablePose, table: TableConfig, grid: int = 5, inset: float = 0.03) -> np.ndarray:
    """(grid x grid, 3) robot-frame points on the table surface for the fingertip to touch."""
    if grid < 2:
        raise ValueError(f"grid must be >= 2 points per side, got {grid}")
    s = np.linspace(-table.half + inset, table.half - inset, grid)
    xx, yy = np.meshgrid(s, s)
    points = np.stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)], axis=1)
    return pose.table_to_robot(points)


def simulate_clicks(camera: Camera, pose: TablePose, robot_points, noise_px: float = 1.0,
                    seed: int = 0) -> np.ndarray:
    """The pixels (N, 2) a person clicks on the fingertip at each robot point, with Gaussian noise."""
    if noise_px < 0:
        raise ValueError(f"noise_px must be >= 0, got {noise_px}")
    table = pose.robot_to_table(np.asarray(robot_points, dtype=np.float64))
    uv = camera.project(table)[..., :2]
    return uv + np.random.default_rng(seed).normal(0.0, noise_px, uv.shape)


def exact_pixel_to_robot(camera: Camera, pose: TablePose) -> np.ndarray:
    """The true pixel -> robot XY map on the table plane as a (2, 3) affine matrix (for checking a fit).

    Exact for the world's overhead camera, whose pixel -> table-plane map is affine.
    """
    basis = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    xy = pose.table_to_robot(camera.pixel_to_table(basis)[:, :2])
    return np.stack([xy[1] - xy[0], xy[2] - xy[0], xy[0]], axis=1)


def calibration_error_mm(calibration, camera: Camera, pose: TablePose, n: int = 41) -> np.ndarray:
    """How far a fitted calibration maps table pixels from where they truly are: millimetres, at an
    n x n grid of points over the whole table (only a simulated set-up knows the truth to compare with)."""
    half = camera.table.half
    s = np.linspace(-half, half, n)
    pixels = camera.table_to_pixel(np.stack([g.ravel() for g in np.meshgrid(s, s)], axis=1))
    truth = np.concatenate([pixels, np.ones((len(pixels), 1))], axis=1) @ exact_pixel_to_robot(camera, pose).T
    return 1000 * np.linalg.norm(calibration.pixel_to_robot(pixels) - truth, axis=1)


class SimulatedArm:
    """A robot arm with a parallel gripper over a `ClothWorld`, implementing `Robot`.

    Moves follow a minimum-jerk profile whose peak speed is the commanded one (1.875 x the mean),
    sampled at the world's physics time step; cloth held by the fingers follows them through the
    physics, the rest of the time the cloth lies still. The arm refuses targets outside its own
    `workspace` (ValueError), as a real controller's limits would. `trace` records every sampled
    fingertip position with the opening and whether cloth was held; `elapsed` the motion time (s).
    """

    def __init__(self, world: ClothWorld, pose: TablePose | None = None, workspace: Workspace | None = None,
                 home: tuple[float, float, float] | None = None) -> None:
        self.world = world
        self.pose = pose or TablePose()
        self.workspace = workspace or default_workspace(self.pose, world.config.table)
        self.position = np.array(home if home is not None else (*self.pose.table_to_robot(np.zeros(2)),
                                                                 self.pose.z + 0.15), dtype=np.float64)
        if not self.workspace.contains(self.position):
            raise ValueError(f"home {self.position.round(3).tolist()} lies outside the workspace {self.workspace}")
        self.yaw = 0.0
        self.gripper = 0.0
        self.elapsed = 0.0
        self.last_grasp = np.zeros(0, dtype=np.int64)  # particles the last close took
        self.trace: list[tuple[float, float, float, float, bool]] = []
        self._held = np.zeros(0, dtype=np.int64)
        self._held_start: np.ndarray | None = None
        self._grip_origin: np.ndarray | None = None  # fingertip at the grasp, table frame
        self._grip_yaw = 0.0
        self._snapshot = None  # cloth state before the grasp, restored if the physics fails

    @property
    def holding(self) -> bool:
        return self._held.size > 0

    def trace_array(self) -> np.ndarray:
        """(N, 5): fingertip x, y, z (robot frame, m), finger opening (m), 1 while holding cloth."""
        return np.array(self.trace, dtype=np.float64).reshape(-1, 5)

    # ----------------------------------------------------------------- Robot
    def move_to(self, position, yaw: float, speed: float) -> None:
        self._move(self._checked(position, yaw, speed, self.workspace.max_speed), yaw, speed)

    def move_until_contact(self, position, yaw: float, speed: float) -> np.ndarray:
        target = self._checked(position, yaw, speed, self.workspace.max_contact_speed)
        if np.linalg.norm(target[:2] - self.position[:2]) > 1e-6 or target[2] > self.position[2]:
            raise ValueError("the simulated arm's guarded moves go straight down; got a move from "
                             f"{self.position.round(4).tolist()} to {target.round(4).tolist()}")
        first = self._contact_z(target[:2])
        if first < target[2] - 1e-9:
            raise ContactError(f"descended to z = {target[2]:+.4f} m without contact (the surface below is at "
                               f"{first:+.4f} m): is the table lower than calibrated?")
        stop = np.array([target[0], target[1], min(first, self.position[2])])
        self._move(stop, yaw, speed)
        return stop.copy()

    def set_gripper(self, width: float) -> None:
        if not (math.isfinite(width) and 0 <= width <= self.workspace.max_gripper):
            raise ValueError(f"gripper opening {width} m outside [0, {self.workspace.max_gripper}] m")
        if width < self.gripper and not self.holding:
            self._grasp(self.gripper)
        elif width > self.gripper and self.holding:
            self._release()
        self.gripper = float(width)
        self._record(self.position)

    # -------------------------------------------------------------- internals
    def _checked(self, position, yaw: float, speed: float, limit: float) -> np.ndarray:
        p = np.asarray(position, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not self.workspace.contains(p):
            raise ValueError(f"target {p.round(4).tolist()} m lies outside the arm's workspace "
                             f"{self.workspace.low} - {self.workspace.high}")
        if not (math.isfinite(yaw) and abs(yaw) <= self.workspace.max_yaw):
            raise ValueError(f"wrist yaw {yaw} rad beyond the arm's +-{self.workspace.max_yaw} rad")
        if not (math.isfinite(speed) and 0 < speed <= limit):
            raise ValueError(f"speed {speed} m/s outside (0, {limit}] m/s")
        return p

    def _record(self, position: np.ndarray) -> None:
        self.trace.append((*map(float, position), self.gripper, self.holding))

    def _contact_z(self, xy_robot: np.ndarray) -> float:
        """Robot z at which the fingertips (and anything they hold) first touch what lies below."""
        sim, state = self.world.sim, self.world.state
        xy = self.pose.robot_to_table(xy_robot)
        keep = np.ones(len(state.positions), dtype=bool)
        keep[self._held] = False
        reach = grasp_reach(self.gripper, sim.cloth.spacing)
        near = keep & (np.linalg.norm(state.positions[:, :2] - xy, axis=1) <= reach)
        surface = float(state.positions[near, 2].max()) + sim.radius if near.any() else 0.0
        below = 0.0
        if self.holding:  # the held bundle hangs below the fingertips
            tip = self.position[2] - self.pose.z
            below = max(0.0, tip - (float(state.positions[self._held, 2].min()) - sim.radius))
        return self.pose.z + surface + below

    def _move(self, target: np.ndarray, yaw: float, speed: float) -> None:
        dt = self.world.config.sim.dt
        duration = max(1.875 * float(np.linalg.norm(target - self.position)) / speed,
                       1.875 * abs(yaw - self.yaw) / WRIST_SPEED)
        n = max(1, int(math.ceil(duration / dt)))
        s = min_jerk(np.arange(1, n + 1) / n)
        path = self.position + s[:, None] * (target - self.position)
        yaws = self.yaw + s * (yaw - self.yaw)
        if self.holding:
            self._carry(path, yaws)
        for p in path:
            self._record(p)
        self.position, self.yaw = target.copy(), float(yaw)
        self.elapsed += n * dt

    def _carry(self, path: np.ndarray, yaws: np.ndarray) -> None:
        """Move the held particles rigidly with the fingertips (and the wrist's turn) through the physics."""
        tips = self.pose.robot_to_table(path)
        offsets = self._held_start - self._grip_origin
        turn = yaws - self._grip_yaw
        c, s = np.cos(turn)[:, None], np.sin(turn)[:, None]
        pins = np.empty((len(path), len(self._held), 3))
        pins[..., 0] = tips[:, None, 0] + c * offsets[None, :, 0] - s * offsets[None, :, 1]
        pins[..., 1] = tips[:, None, 1] + s * offsets[None, :, 0] + c * offsets[None, :, 1]
        pins[..., 2] = tips[:, None, 2] + offsets[None, :, 2]
        try:
            self.world.sim.run(self.world.state, len(path), self._held, pins)
        except SimulationError:
            self._abort()
            raise

    def _grasp(self, opening: float) -> None:
        """Close on the cloth under the fingertips: the opening decides which layers are taken."""
        sim, state = self.world.sim, self.world.state
        tip = self.pose.robot_to_table(self.position)
        taken = select_grasp(state.positions, tip[:2], opening, sim.cloth.spacing, sim.cloth.thickness)
        if taken.size and tip[2] > float(state.positions[taken, 2].max()) + sim.radius + 0.5 * sim.cloth.thickness:
            taken = taken[:0]  # the fingers closed in the air above the cloth
        self.last_grasp = taken
        if taken.size:
            self._snapshot = state.copy()
            self._held = taken
            self._held_start = state.positions[taken].copy()
            self._grip_origin = tip
            self._grip_yaw = self.yaw

    def _release(self) -> None:
        state = self.world.state
        state.velocities[self._held] = 0.0
        self._drop_hold()
        try:
            self.world.settle()
        except SimulationError:
            self.world.state = self._snapshot
            raise
        finally:
            self._snapshot = None
        self.world.keep_on_table(state)

    def _drop_hold(self) -> None:
        self._held = np.zeros(0, dtype=np.int64)
        self._held_start = self._grip_origin = None

    def _abort(self) -> None:
        """The physics failed mid-carry: put the cloth back as it was before the grasp, let go."""
        self.world.state, self._snapshot = self._snapshot, None
        self._drop_hold()


class SimulatedCamera:
    """The world's overhead camera as a closed loop sees it: `capture()` renders a (noisy) frame,
    `camera` is the model the policy observes through, `measure()` judges the cloth's true state."""

    def __init__(self, world: ClothWorld, noise: bool = True) -> None:
        self.world = world
        self.noise = noise

    @property
    def camera(self) -> Camera:
        return self.world.camera

    def capture(self) -> Frame:
        return self.world.render(noise=self.noise)

    def measure(self, frame: Frame | None = None):
        """The paper's metrics of the cloth now, on the mask of `frame` (default: a noise-free render)."""
        return self.world.measure(frame)
