"""Choreography: how a person's hand performs one pick-and-place in front of the camera.

For every action the camera first sees a still scene with no hand; then the hand enters from a
border of the image, reaches above the pick point, descends while closing its pinch (the pads meet
on the cloth), carries the grasped point along the action's arc while the simulated cloth follows,
opens at the place point and leaves the view while the cloth settles; the scene is still again.

Durations, approach direction and hand attitude vary per action from a seeded generator, like a
person's would. The output is a list of `ScriptFrame`s (cloth particles + hand state per video
frame) and the ground-truth event frames; rendering happens elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..world.actions import ActionResult, min_jerk
from ..world.camera import Camera
from .hand import HandKinematics, HandPose, hand_quaternion, open_pose, pinch_pose, rotation_matrix


@dataclass(frozen=True)
class Timing:
    """Phase durations (seconds, each drawn uniformly from its range) and the video frame rate."""

    fps: float = 15.0
    still: tuple[float, float] = (1.2, 1.8)
    enter: tuple[float, float] = (0.8, 1.2)
    descend: tuple[float, float] = (0.45, 0.65)
    hold: tuple[float, float] = (0.15, 0.3)
    carry_per_metre: tuple[float, float] = (4.0, 5.5)
    min_carry: float = 0.6
    release: tuple[float, float] = (0.25, 0.4)
    leave: tuple[float, float] = (0.7, 1.1)
    hover_height: tuple[float, float] = (0.05, 0.08)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and 1 <= self.fps <= 120):
            raise ValueError(f"fps must lie in [1, 120], got {self.fps}")

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass
class HandState:
    """Where the hand is in one frame: joint pose, wrist position (world, m), orientation (w,x,y,z)."""

    pose: HandPose
    wrist: np.ndarray
    quat: np.ndarray


@dataclass
class ScriptFrame:
    """One video frame to render: the cloth particles and the hand (None: out of view)."""

    positions: np.ndarray
    hand: HandState | None = None


@dataclass
class ActionScript:
    """The frames of one action and its ground-truth events (frame indices within the episode)."""

    frames: list[ScriptFrame] = field(default_factory=list)
    pinch_close: int = -1
    pinch_open: int = -1
    still_before: tuple[int, int] = (0, 0)


def _min_jerk(n: int) -> np.ndarray:
    return min_jerk(np.linspace(0.0, 1.0, max(n, 2)))


class Choreographer:
    """Turns executed actions into hand-and-cloth frame sequences for one episode."""

    def __init__(self, camera: Camera, kinematics: HandKinematics, rng: np.random.Generator,
                 timing: Timing | None = None, leave_view: bool = True, pinch: HandPose | None = None,
                 grasp_of: Callable[[HandPose], np.ndarray] | None = None) -> None:
        """`pinch` is the pose that holds the cloth (default: the solved pads-touching pinch) and
        `grasp_of` where a pose holds it, in the hand frame (default: between the fingertip pads,
        `HandKinematics.grasp_point`); the gesture clips pass a cloth pinch or a lateral pinch."""
        self.camera = camera
        self.kin = kinematics
        self.rng = rng
        self.timing = timing or Timing()
        self.leave_view = leave_view
        self.open = open_pose()
        self.pinch = pinch if pinch is not None else pinch_pose(kinematics.style)
        self.grasp_of = grasp_of if grasp_of is not None else kinematics.grasp_point
        self.grasp_local = self.grasp_of(self.pinch)
        self.speed = float(rng.uniform(0.85, 1.2))  # this person's overall pace
        self.heading = float(rng.uniform(math.radians(70), math.radians(110)))  # where they stand

    # ---------------------------------------------------------------- timing
    def _frames(self, span: tuple[float, float]) -> int:
        seconds = float(self.rng.uniform(*span)) / self.speed
        return max(2, int(round(seconds * self.timing.fps)))

    # --------------------------------------------------------------- posture
    def _attitude(self) -> tuple[float, float, float]:
        """Yaw, pitch, roll of the hand for one action (fingers point away from the person)."""
        yaw = self.heading + float(self.rng.normal(0.0, math.radians(22)))
        pitch = float(self.rng.uniform(0.0, math.radians(15)))
        roll = float(self.rng.uniform(0.0, math.radians(35)))
        return yaw, pitch, roll if self.kin.style.right else -roll

    def _wrist_for(self, grasp: np.ndarray, pose: HandPose, quat: np.ndarray) -> np.ndarray:
        """Wrist position that puts the pinch point of `pose` at world point `grasp`."""
        local = self.grasp_of(pose) if pose is not self.pinch else self.grasp_local
        return np.asarray(grasp, dtype=float) - rotation_matrix(quat) @ local

    def out_of_view(self, wrist: np.ndarray, quat: np.ndarray, pose: HandPose, margin_px: float = 12.0) -> bool:
        """True when no part of the hand (geom centres widened by their size) projects into the image."""
        data = self.kin.data
        self.kin.set_pose(data, pose, wrist, quat)
        h, w = self.camera.image_size
        centres = data.geom_xpos
        if np.any(centres[:, 2] >= self.camera.config.distance - 0.05):
            return False
        uvz = self.camera.project(centres)
        reach = self.camera.config.fx * np.max(self.kin.model.geom_rbound) / uvz[:, 2] + margin_px
        inside = (uvz[:, 0] > -reach) & (uvz[:, 0] < w - 1 + reach) & (uvz[:, 1] > -reach) & (uvz[:, 1] < h - 1 + reach)
        return not bool(np.any(inside))

    def _offscreen(self, target: np.ndarray, quat: np.ndarray, direction: float) -> np.ndarray:
        """A wrist position beyond the image border, reached from `target` going `direction` (radians)."""
        away = np.array([math.cos(direction), math.sin(direction), 0.0])
        base = self._wrist_for(target, self.open, quat)
        for distance in np.arange(0.10, 1.2, 0.02):
            wrist = base + away * distance + np.array([0.0, 0.0, 0.06])
            if self.out_of_view(wrist, quat, self.open):
                return wrist
        raise RuntimeError("could not find a hand position outside the camera's view")

    # ---------------------------------------------------------------- script
    def still(self, positions: np.ndarray, start: int, hand: HandState | None = None) -> ActionScript:
        """Still frames of the cloth (the observation a tracker keeps); `hand` if it stays in view."""
        n = self._frames(self.timing.still)
        script = ActionScript(frames=[ScriptFrame(positions, hand) for _ in range(n)])
        script.still_before = (start, start + n)
        return script

    def action(self, before: np.ndarray, result: ActionResult, after: np.ndarray, start: int,
               substep_dt: float) -> ActionScript:
        """Frames of the hand performing `result` (executed with recorded frames), from frame `start`.

        `before` and `after` are the settled cloth particles; `substep_dt` is the simulated time
        between two of the result's recorded frames.
        """
        t = self.timing
        frames: list[ScriptFrame] = []
        yaw, pitch, roll = self._attitude()
        quat = hand_quaternion(yaw, pitch, roll)
        pick, place = np.asarray(result.pick, float), np.asarray(result.place, float)
        hover = pick + np.array([0.0, 0.0, float(self.rng.uniform(*t.hover_height))])
        enter_dir = yaw + math.pi + float(self.rng.normal(0.0, math.radians(15)))
        start_wrist = self._offscreen(hover, quat, enter_dir)
        hover_wrist = self._wrist_for(hover, self.open, quat)

        # enter: open hand from beyond the border to above the pick point
        for s in _min_jerk(self._frames(t.enter))[1:]:
            frames.append(ScriptFrame(before, HandState(self.open, start_wrist + s * (hover_wrist - start_wrist), quat)))
        # descend while closing: the pads meet exactly when the pinch point reaches the cloth
        n = self._frames(t.descend)
        for k, s in enumerate(_min_jerk(n + 1)[1:], start=1):
            pose = HandPose.blend(self.open, self.pinch, (k / n - 0.25) / 0.75)
            point = hover + s * (pick - hover)
            frames.append(ScriptFrame(before, HandState(pose, self._wrist_for(point, pose, quat), quat)))
        pinch_close = start + len(frames) - 1
        pick_wrist = self._wrist_for(pick, self.pinch, quat)
        for _ in range(self._frames(t.hold)):
            frames.append(ScriptFrame(before, HandState(self.pinch, pick_wrist, quat)))

        # carry: the cloth's recorded frames, resampled to a human pace; the pinch follows the gripper
        carry = [(p, g) for p, g in zip(result.frames, result.frame_gripper) if g is not None]
        settle = [p for p, g in zip(result.frames, result.frame_gripper) if g is None]
        distance = float(np.linalg.norm(place[:2] - pick[:2]))
        n = max(2, int(round(max(t.min_carry, distance * self.rng.uniform(*t.carry_per_metre)) / self.speed * t.fps)))
        if carry:
            for k in np.linspace(0, len(carry) - 1, n).round().astype(int)[1:]:
                positions, grip = carry[k]
                frames.append(ScriptFrame(positions, HandState(self.pinch, self._wrist_for(grip, self.pinch, quat), quat)))
        else:  # a missed grasp: the hand still goes through the motion
            for s in _min_jerk(n)[1:]:
                grip = pick + s * (place - pick)
                frames.append(ScriptFrame(before, HandState(self.pinch, self._wrist_for(grip, self.pinch, quat), quat)))
        release_wrist = self._wrist_for(place, self.pinch, quat)

        # release and leave while the cloth settles in real time
        per_frame = max(1, int(round(1.0 / t.fps / substep_dt)))
        settle_frames = settle[per_frame - 1 :: per_frame] if settle else []
        pinch_open = start + len(frames)
        n_release = self._frames(t.release)
        hand_path: list[HandState] = []
        for k in range(1, n_release + 1):
            pose = HandPose.blend(self.pinch, self.open, k / n_release)
            lift = np.array([0.0, 0.0, 0.02 * k / n_release])
            hand_path.append(HandState(pose, release_wrist + lift, quat))
        exit_wrist = self._offscreen(place + np.array([0.0, 0.0, 0.05]), quat,
                                     yaw + math.pi + float(self.rng.normal(0.0, math.radians(25))))
        from_wrist = hand_path[-1].wrist
        if self.leave_view:
            for s in _min_jerk(self._frames(t.leave))[1:]:
                hand_path.append(HandState(self.open, from_wrist + s * (exit_wrist - from_wrist), quat))
        else:  # a person who keeps the hand hovering in view (a hard case for the tracker)
            hover_after = from_wrist + np.array([0.0, 0.0, 0.06])
            for s in _min_jerk(self._frames(t.leave))[1:]:
                hand_path.append(HandState(self.open, from_wrist + s * (hover_after - from_wrist), quat))
        for k in range(max(len(hand_path), len(settle_frames))):
            positions = settle_frames[k] if k < len(settle_frames) else after
            hand = hand_path[k] if k < len(hand_path) else (None if self.leave_view else hand_path[-1])
            frames.append(ScriptFrame(positions, hand))
        if frames[-1].hand is not None or frames[-1].positions is not after:
            frames.append(ScriptFrame(after, None if self.leave_view else frames[-1].hand))
        return ActionScript(frames=frames, pinch_close=pinch_close, pinch_open=pinch_open)
