"""The closed loop a user runs: observe, let the policy choose a pick and a place, plan, check, execute.

`run_policy(policy, robot, camera, steps, calibration=..., workspace=...)` repeats, for each step:
capture a frame; `policy.act(frame, camera.camera)` picks a camera pixel to grasp and one to place at
(and the paper's grasp width); the calibration maps both pixels to the robot's XY; the depth image
gives the height the carry must clear; the primitive is planned, checked against the workspace and
executed. An unsafe plan (or a frame with no cloth in it) ends the episode with the reason recorded
instead of moving the arm. Nothing here imports torch: any object with an `act` method will do.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import cv2
import numpy as np

from ..dataset.observation import ObservationError
from ..geometry import paper_grasp_width
from ..world import Camera, Frame, cloth_mask, episode_success
from .arm import Robot, execute_plan
from .calibration import Calibration
from .primitive import Plan, PrimitiveConfig, UnsafePlanError, Workspace, plan_pick_and_place

#: Half-width (metres) of the band around the carry line whose cloth the carry must clear: the
#: widest grasp's reach plus a margin for the hanging cloth.
CLEARANCE_BAND = 0.02


class CameraSource(Protocol):
    """What the loop observes through: frames, and the camera model the policy maps pixels with."""

    camera: Camera

    def capture(self) -> Frame: ...


@dataclass(eq=False)
class PolicyStep:
    """One executed step: the policy's choice (camera pixels), its robot-frame plan, what followed."""

    pick_uv: np.ndarray
    place_uv: np.ndarray
    grasp_width: float
    clearance: float  # metres above the table the carry had to clear
    plan: Plan
    contact: np.ndarray | None  # where the descent touched, robot frame
    metrics: Any = None  # after the step, from `measure`

    def to_dict(self) -> dict:
        return {"pick_uv": self.pick_uv.tolist(), "place_uv": self.place_uv.tolist(),
                "grasp_width": self.grasp_width, "clearance": self.clearance,
                "contact": None if self.contact is None else self.contact.tolist(),
                "metrics": self.metrics.to_dict() if hasattr(self.metrics, "to_dict") else self.metrics,
                "plan": self.plan.to_dict()}


@dataclass(eq=False)
class RobotEpisode:
    """A closed-loop run: the steps taken, every frame seen (the first before any action) and, if it
    ended early, why."""

    steps: list[PolicyStep] = field(default_factory=list)
    frames: list[Frame] = field(default_factory=list, repr=False)
    initial_metrics: Any = None
    stopped: str | None = None

    @property
    def history(self) -> list:
        """The metrics before the first action and after each step."""
        return [self.initial_metrics] + [s.metrics for s in self.steps]

    def summary(self) -> dict:
        """The paper's episode metrics (ISC = best coverage, best IoU, success), when measured."""
        out: dict = {"steps": len(self.steps), "stopped": self.stopped}
        history = self.history
        if all(m is not None for m in history):
            best, success = episode_success(history)
            out.update(isc=max(m.coverage for m in history), iou=history[best].iou, best_step=best,
                       success=success, final=history[-1].to_dict())
        return out


def path_clearance(frame: Frame, camera: Camera, pick_uv, place_uv, band: float = CLEARANCE_BAND) -> float:
    """Height (m above the table) of the highest cloth within `band` metres of the pick -> place line.

    From the frame's depth on its IR cloth mask, as a robot with a depth camera would see it.
    """
    mask = cloth_mask(frame.ir)
    height = np.where(mask, np.nan_to_num(camera.height_from_depth(frame.depth), nan=0.0), 0.0)
    band_px = max(1, int(round(band * camera.pinhole.fx / camera.pinhole.distance)))
    line = np.zeros(mask.shape, dtype=np.uint8)
    a = tuple(int(round(v)) for v in np.asarray(pick_uv, dtype=np.float64))
    b = tuple(int(round(v)) for v in np.asarray(place_uv, dtype=np.float64))
    cv2.line(line, a, b, 1, thickness=2 * band_px + 1)
    cv2.circle(line, a, band_px, 1, thickness=-1)
    on = line.astype(bool)
    return float(max(0.0, height[on].max())) if on.any() else 0.0


def choose_grasp_width(frame: Frame, camera: Camera, pick_uv, place_uv) -> float:
    """The paper's grasp width for camera pixels: wide (3 cm) when the pick is within ~10 of the
    paper's pixels (1.3 cm) of the cloth mask's edge or the place lands on the cloth, else the
    7 mm top-layer pinch. On the full-resolution IR mask (the policy does the same on its 64x64 one)."""
    mask = cloth_mask(frame.ir)
    pixel_size = camera.pinhole.distance / camera.pinhole.fx
    pick = np.rint(np.asarray(pick_uv, dtype=np.float64)).astype(int)
    place = np.rint(np.asarray(place_uv, dtype=np.float64)).astype(int)
    return float(paper_grasp_width(mask, (pick[1], pick[0]), (place[1], place[0]), pixel_size))


def run_policy(policy, robot: Robot, camera: CameraSource, steps: int = 15, *, calibration: Calibration,
               workspace: Workspace, config: PrimitiveConfig | None = None,
               measure: Callable[[Frame], Any] | None = None) -> RobotEpisode:
    """Run `policy` on `robot` for `steps` pick-and-places, observing through `camera`.

    `policy.act(frame, camera.camera)` must return an object with `pick_uv`, `place_uv` (camera
    pixels) and `grasp_width` (metres), as a `handfold.policy.Policy`'s `PolicyAction` does. `measure(frame)`, if given,
    scores each frame (e.g. `SimulatedCamera.measure`). An unsafe plan or a frame without cloth ends
    the episode early, with the reason in `stopped`.
    """
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    frame = camera.capture()
    episode = RobotEpisode(frames=[frame], initial_metrics=measure(frame) if measure else None)
    for _ in range(steps):
        try:
            action = policy.act(frame, camera.camera)
        except ObservationError as err:
            episode.stopped = f"no usable observation: {err}"
            break
        pick_uv = np.asarray(action.pick_uv, dtype=np.float64)
        place_uv = np.asarray(action.place_uv, dtype=np.float64)
        clearance = path_clearance(frame, camera.camera, pick_uv, place_uv)
        try:
            plan = plan_pick_and_place(calibration.pixel_to_robot(pick_uv), calibration.pixel_to_robot(place_uv),
                                       float(action.grasp_width), table_z=calibration.table_z,
                                       clearance=clearance, config=config, workspace=workspace)
        except UnsafePlanError as err:
            episode.stopped = str(err)
            break
        contact = execute_plan(plan, robot, workspace)
        frame = camera.capture()
        episode.frames.append(frame)
        episode.steps.append(PolicyStep(pick_uv, place_uv, float(action.grasp_width), clearance, plan, contact,
                                        measure(frame) if measure else None))
    return episode
