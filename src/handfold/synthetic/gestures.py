"""Gesture clips: the rendered hand holds one posture over the cloth, recorded like a demonstration.

A tracker that takes any closing of thumb and index tips for a pinch turns a fist, a thumbs-up and
similar postures into picks and places. These clips test that it does not, and that the pinches a
person really holds cloth with still count: each is a normal recording folder (`handfold.recording`)
of one posture.

- A *gesture* clip (`NOT_PINCHES`: fist, thumbs-up, pointing, open palm): a still scene, the hand
  comes in open from the border, closes into the posture over the cloth, holds it for
  `GestureSpec.hold` seconds (drifting a centimetre or two, as a hand does), opens and leaves; a
  still scene again. Its ground truth has no action.
- A *pinch* clip (`PINCHES`: the pads a cloth's thickness apart, or the thumb against the side of
  the index): one pick-and-place of the cloth performed with that pinch, choreographed like a
  demonstration's action (`Choreographer.action`). Its ground truth has that one action.

`record_gesture` writes one clip; `record_gesture_set` several, with different seeds and hands.
Nothing here changes how demonstrations are recorded (`handfold.synthetic.generate`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..world import ClothWorld, crumpled
from ..geometry import NARROW_GRASP
from ..world.actions import min_jerk, pick_and_place
from ..world.config import CameraConfig, WorldConfig
from .choreography import Choreographer, HandState, ScriptFrame, Timing
from .generate import RECORD_EVERY, RECORDING_CAMERA, FrameEmitter, _gt_point
from .hand import (SKIN_TONES, SLEEVE_COLOURS, HandKinematics, HandPose, HandStyle, cloth_pinch_pose, fist_pose,
                   hand_quaternion, lateral_pinch_pose, open_palm_pose, pointing_pose, thumbs_up_pose)
from .scene import HandRenderer

#: Postures that bring no cloth along: a tracker must report no action for them.
NOT_PINCHES = ("fist", "thumbs_up", "pointing", "open_palm")
#: Pinches that hold cloth: a tracker must report their one pick-and-place.
PINCHES = ("cloth_pinch", "lateral_pinch")
GESTURES = NOT_PINCHES + PINCHES


def gesture_pose(gesture: str, style: HandStyle) -> HandPose:
    """The hand pose of a gesture (`GESTURES`) for one hand style."""
    poses = {"fist": lambda: fist_pose(style), "thumbs_up": thumbs_up_pose, "pointing": lambda: pointing_pose(style),
             "open_palm": open_palm_pose, "cloth_pinch": lambda: cloth_pinch_pose(style),
             "lateral_pinch": lambda: lateral_pinch_pose(style)}
    if gesture not in poses:
        raise ValueError(f"gesture must be one of {GESTURES}, got {gesture!r}")
    return poses[gesture]()


@dataclass(frozen=True)
class GestureSpec:
    """One gesture clip: which posture, the seed of the cloth and of the motion, the hand's look,
    the camera (the recordings' one by default) and how long the posture is held (seconds)."""

    gesture: str
    seed: int
    style: HandStyle | None = None  # None: drawn from the seed
    camera: CameraConfig = RECORDING_CAMERA
    timing: Timing = Timing()
    hold: float = 1.0

    def __post_init__(self) -> None:
        if self.gesture not in GESTURES:
            raise ValueError(f"gesture must be one of {GESTURES}, got {self.gesture!r}")
        if not (math.isfinite(self.hold) and 0.2 <= self.hold <= 10.0):
            raise ValueError(f"hold must lie in [0.2, 10] seconds, got {self.hold}")


def _attitude(gesture: str, chor: Choreographer, rng: np.random.Generator, right: bool) -> tuple[float, np.ndarray]:
    """The hand's heading and orientation while it holds `gesture`: a demonstration's attitude,
    except that a thumbs-up is rolled 25-75 degrees (thumb towards the camera) and an open palm is
    shown back or palm up at random."""
    yaw, pitch, roll = chor._attitude()
    side = 1.0 if right else -1.0
    if gesture == "thumbs_up":
        roll = side * math.radians(float(rng.uniform(25.0, 75.0)))
    elif gesture == "open_palm" and rng.random() < 0.5:
        roll = side * math.radians(float(rng.uniform(160.0, 180.0)))
    return yaw, hand_quaternion(yaw, pitch, roll)


def _top_point(positions: np.ndarray, rng: np.random.Generator, spread: float) -> np.ndarray:
    """A point on top of the cloth near its middle: the highest particle within 1.5 cm of a point
    drawn within `spread` metres of the cloth's centre."""
    centre = positions[:, :2].mean(axis=0) + rng.uniform(-spread, spread, size=2)
    near = np.linalg.norm(positions[:, :2] - centre, axis=1) < 0.015
    candidates = positions[near] if near.any() else positions[[int(np.argmin(np.linalg.norm(positions[:, :2] - centre,
                                                                                              axis=1)))]]
    return candidates[int(np.argmax(candidates[:, 2]))].copy()


def _gesture_frames(chor: Choreographer, pose: HandPose, yaw: float, quat: np.ndarray, positions: np.ndarray,
                    over: np.ndarray, hold_frames: int, rng: np.random.Generator) -> tuple[list[ScriptFrame], int]:
    """The hand (heading `yaw`, turned by `quat`) entering open, closing into `pose` as it arrives
    above `over`, holding it while it drifts, opening again and leaving: a posture that closes and
    opens like a pinch does, the hardest case for a tracker. The frames, and the index of the first
    frame of the hold."""
    t = chor.timing
    enter_dir = yaw + math.pi + float(rng.normal(0.0, math.radians(15)))
    start = chor._offscreen(over, quat, enter_dir)
    arrive = chor._wrist_for(over, pose, quat)
    frames: list[ScriptFrame] = []
    n = chor._frames(t.enter)
    for k, s in enumerate(min_jerk(np.linspace(0.0, 1.0, n + 1))[1:], start=1):
        hand_pose = HandPose.blend(chor.open, pose, (k / n - 0.3) / 0.7)
        frames.append(ScriptFrame(positions, HandState(hand_pose, start + s * (arrive - start), quat)))
    hold_start = len(frames)
    drift = np.append(rng.normal(0.0, 0.01, size=2), float(rng.uniform(-0.01, 0.01)))
    for s in min_jerk(np.linspace(0.0, 1.0, hold_frames)):
        frames.append(ScriptFrame(positions, HandState(pose, arrive + s * drift, quat)))
    leave_from = arrive + drift
    n = chor._frames(t.release)
    for k in range(1, n + 1):
        frames.append(ScriptFrame(positions, HandState(HandPose.blend(pose, chor.open, k / n), leave_from, quat)))
    end = chor._offscreen(over + drift, quat, yaw + math.pi + float(rng.normal(0.0, math.radians(25))))
    for s in min_jerk(np.linspace(0.0, 1.0, chor._frames(t.leave) + 1))[1:]:
        frames.append(ScriptFrame(positions, HandState(chor.open, leave_from + s * (end - leave_from), quat)))
    frames.append(ScriptFrame(positions, None))
    return frames, hold_start


def record_gesture(spec: GestureSpec, out: str | Path, overwrite: bool = False) -> dict:
    """Record one gesture clip into the folder `out` (a recording folder with ground truth); its summary.

    The cloth is a seeded crumpled one; the hand's look is drawn from the seed unless `spec.style`
    gives it. A pinch clip's ground-truth action has the keys a demonstration's has
    (`handfold.truth.match_actions` scores it); a gesture clip's `actions` is empty.
    """
    world = ClothWorld(WorldConfig(camera=spec.camera), seed=spec.seed)
    world.set_state(crumpled(world, spec.seed))
    rng = np.random.default_rng([spec.seed, 23])
    style = spec.style or HandStyle.random(rng)
    pose = gesture_pose(spec.gesture, style)
    renderer = HandRenderer(world.camera, style)
    kin: HandKinematics = renderer.kinematics
    pinching = spec.gesture in PINCHES
    grasp_of = kin.side_grasp_point if spec.gesture == "lateral_pinch" else None
    chor = Choreographer(world.camera, kin, rng, spec.timing, pinch=pose if pinching else None, grasp_of=grasp_of)
    camera = world.camera
    frames_out = FrameEmitter.open(world, renderer, out, spec.timing.fps, overwrite)
    writer = frames_out.writer
    emit = frames_out.emit

    actions: list[dict] = []
    stills: list[list[int]] = []
    hold: list[int] = []
    with frames_out.recording():
        before = world.state.copy()
        first = chor.still(before.positions, writer.n_frames)
        emit(first.frames)
        stills.append(list(first.still_before))
        if pinching:
            pick3 = _top_point(before.positions, rng, 0.05)
            toward = -pick3[:2] / max(float(np.linalg.norm(pick3[:2])), 1e-6)
            angle = float(rng.normal(0.0, math.radians(40)))
            turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
            place_xy = pick3[:2] + turn @ toward * float(rng.uniform(0.06, 0.10))
            replay = before.copy()
            result = pick_and_place(world.sim, replay, pick3[:2], place_xy, NARROW_GRASP, record_every=RECORD_EVERY)
            after = replay.positions.copy()
            script = chor.action(before.positions, result, after, writer.n_frames,
                                 world.config.sim.dt * RECORD_EVERY)
            emit(script.frames)
            hold = [script.pinch_close, script.pinch_open]
            last = chor.still(after, writer.n_frames)
            emit(last.frames)
            stills.append(list(last.still_before))
            actions.append({"pick": _gt_point(camera, result.pick, pick3[:2]),
                            "place": _gt_point(camera, result.place, place_xy),
                            "grasp_width": NARROW_GRASP, "phase": "gesture", "gesture": spec.gesture,
                            "pinch_close_frame": script.pinch_close, "pinch_open_frame": script.pinch_open,
                            "observation_before": stills[0], "observation_after": stills[1],
                            "missed_grasp": bool(result.missed)})
        else:
            over = _top_point(before.positions, rng, 0.05) + np.array([0.0, 0.0, float(rng.uniform(0.04, 0.08))])
            yaw, quat = _attitude(spec.gesture, chor, rng, style.right)
            hold_frames = max(2, int(round(spec.hold * spec.timing.fps)))
            frames, hold_start = _gesture_frames(chor, pose, yaw, quat, before.positions, over, hold_frames, rng)
            start = writer.n_frames
            emit(frames)
            hold = [start + hold_start, start + hold_start + hold_frames]
            last = chor.still(before.positions, writer.n_frames)
            emit(last.frames)
            stills.append(list(last.still_before))
        ground_truth = {"seed": spec.seed, "gesture": spec.gesture, "actions": actions, "still_intervals": stills,
                        "gesture_frames": hold, "hand": style.to_dict(), "frames": writer.n_frames,
                        **frames_out.frame_truth(),
                        "note": ("a gesture clip: frame intervals are [start, end); gesture_frames is the hold of the "
                                 "posture (a pinch clip: the frames the pinch closes and opens); a posture that is not "
                                 "a pinch has no action; hand_visibility and still_frames as in a demonstration")}
        metadata = {"kind": "synthetic", "generator": "handfold.synthetic.gestures", "gesture": spec.gesture,
                    "seed": spec.seed, "hold": spec.hold, "timing": spec.timing.to_dict(),
                    "world": world.config.to_dict(), "hand": style.to_dict()}
        writer.close(metadata=metadata, ground_truth=ground_truth)
    return {"path": str(out), "gesture": spec.gesture, "seed": spec.seed, "frames": len(frames_out.visibility),
            "actions": len(actions), "hand": style.to_dict()}


#: The hands of a gesture set, in turn: both sides, every skin tone, with and without a sleeve.
GESTURE_STYLES = (
    HandStyle(right=True, skin=SKIN_TONES["medium"]),
    HandStyle(right=False, skin=SKIN_TONES["dark"], scale=1.05),
    HandStyle(right=True, skin=SKIN_TONES["light"], sleeve=None, scale=0.95),
    HandStyle(right=False, skin=SKIN_TONES["tan"], sleeve=SLEEVE_COLOURS[2]),
    HandStyle(right=True, skin=SKIN_TONES["brown"], sleeve=SLEEVE_COLOURS[1]),
)


def record_gesture_set(out: str | Path, per_gesture: int = 3, seed: int = 300,
                       gestures: tuple[str, ...] = GESTURES, camera: CameraConfig = RECORDING_CAMERA,
                       timing: Timing = Timing(), overwrite: bool = False) -> list[Path]:
    """Record `per_gesture` clips of each gesture into `out`/GESTURE_NN (seeds `seed`, `seed`+1, ...
    across the whole set, hands taken in turn from `GESTURE_STYLES`); the folders, in order. Clips
    already recorded there with the same gesture and seed are kept."""
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    folders = []
    k = 0
    for gesture in gestures:
        for n in range(per_gesture):
            folder = out / f"{gesture}_{n:02d}"
            meta = folder / "recording.json"
            source = json.loads(meta.read_text()).get("source", {}) if meta.exists() else {}
            if overwrite or source.get("gesture") != gesture or source.get("seed") != seed + k:
                record_gesture(GestureSpec(gesture, seed + k, GESTURE_STYLES[k % len(GESTURE_STYLES)], camera, timing),
                               folder, overwrite=True)
            folders.append(folder)
            k += 1
    return folders
