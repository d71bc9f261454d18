"""Record synthetic demonstrations: a demonstrator's actions performed by a rendered hand.

One episode: a crumpled cloth (seeded), the demonstrator chooses each action (the seeing
demonstrator from the camera's frames; the privileged ``oracle`` from the particles), the cloth
world executes it, and the choreographer turns it into hand-and-cloth frames that
the overhead camera renders into RGB, depth and IR streams. The ground truth (true pick and place,
the frames where each pinch closes and opens, the still intervals) goes to `ground_truth.json`.
"""

from __future__ import annotations

import functools
import json
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ..io import write_json_atomic
from ..recording import CameraInfo, RecordingWriter
from ..world import ClothWorld, ScriptedDemonstrator, SeeingDemonstrator, crumpled, episode_success
from ..world.actions import pick_and_place
from ..world.config import CameraConfig, WorldConfig
from .choreography import Choreographer, HandState, ScriptFrame, Timing
from .hand import HandStyle
from .scene import HandRenderer, compose

#: The recordings' camera: the world camera at half resolution (320x240), like an L515's
#: low-resolution depth mode; MediaPipe tracks better at this size (docs/design.md section 2).
RECORDING_CAMERA = CameraConfig(image_width=320, image_height=240, fx=300.0, fy=300.0, cx=159.5, cy=119.5)
#: Who performs the demonstrations: "seeing" (`handfold.world.SeeingDemonstrator`, which acts on
#: camera frames alone) or "oracle" (`handfold.world.ScriptedDemonstrator`, which reads the particles).
DEMONSTRATORS = ("seeing", "oracle")
DEFAULT_DEMONSTRATOR = "seeing"
#: Simulated substeps between two recorded cloth frames (1/60 s at dt = 1/240 s).
RECORD_EVERY = 4
#: The depth stream keeps every third colour frame (5 fps at 15 fps): with lossless storage this
#: is what fits 15 episodes in ~30 MB; the still observations last >= 1.2 s, so each holds >= 5.
DEPTH_EVERY = 3
#: Ground truth calls the cloth still when no particle moved more than this between two frames
#: (0.5 mm at 15 fps: the last of the settling, invisible at 2.3 mm per pixel).
AT_REST = 0.0005


@dataclass(frozen=True)
class EpisodeSpec:
    """What to record: the crumpled start's seed, how many actions at most, the look of the hand."""

    seed: int
    max_actions: int = 15
    camera: CameraConfig = RECORDING_CAMERA
    timing: Timing = Timing()
    style: HandStyle | None = None  # None: drawn from the seed
    leave_view: bool = True
    depth_noise: bool = False  # sensor noise defeats lossless compression; augmentation adds it later
    demonstrator: str = DEFAULT_DEMONSTRATOR  # one of DEMONSTRATORS

    def __post_init__(self) -> None:
        if self.demonstrator not in DEMONSTRATORS:
            raise ValueError(f"demonstrator must be one of {DEMONSTRATORS}, got {self.demonstrator!r}")


def _gt_point(camera, point3: np.ndarray, table_xy: np.ndarray) -> dict:
    uv = camera.project(np.asarray(point3, dtype=float))[:2]
    return {"pixel": [float(uv[0]), float(uv[1])], "world": [float(v) for v in point3],
            "table": [float(table_xy[0]), float(table_xy[1])]}


class FrameEmitter:
    """Renders script frames into a recording, keeping the per-frame truth a camera cannot give.

    For each `ScriptFrame`: the cloth scene (rendered again only when its particles changed), the
    hand over it, composed and written; and, per frame, how much of the hand is in view and whether
    the frame is truly still (no pixel of hand, arm or sleeve in view, now or in the frame before,
    and no particle moved more than `AT_REST` since the frame before). `depth_noise`, when given,
    turns each depth image into the one written (sensor noise). Demonstrations and gesture clips
    (`handfold.synthetic.gestures`) are both recorded through it.
    """

    def __init__(self, world: ClothWorld, renderer: HandRenderer, writer: RecordingWriter,
                 depth_noise: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.world, self.renderer, self.writer = world, renderer, writer
        self.depth_noise = depth_noise
        self.visibility: list[int] = []
        self.still_truth: list[bool] = []
        self._positions: np.ndarray | None = None
        self._scene = None
        self._seen = False

    @classmethod
    def open(cls, world: ClothWorld, renderer: HandRenderer, out: str | Path, fps: float, overwrite: bool = False,
             depth_noise: Callable[[np.ndarray], np.ndarray] | None = None) -> "FrameEmitter":
        """An emitter into a new recording folder `out` (depth every `DEPTH_EVERY` frames); the renderer
        is closed when the folder cannot be opened."""
        try:
            writer = RecordingWriter(out, CameraInfo.from_camera(world.camera), fps, overwrite=overwrite,
                                     depth_every=DEPTH_EVERY)
        except BaseException:
            renderer.close()
            raise
        return cls(world, renderer, writer, depth_noise)

    @contextmanager
    def recording(self) -> Iterator["FrameEmitter"]:
        """Around a recording's script (which ends with `writer.close`): any error aborts the unfinished
        recording, so nothing is left that looks like one; the renderer is closed either way."""
        try:
            yield self
        except BaseException:
            self.writer.abort()
            raise
        finally:
            self.renderer.close()

    def emit(self, frames: list[ScriptFrame]) -> None:
        """Render and write `frames`, in order."""
        camera, world, renderer = self.world.camera, self.world, self.renderer
        for f in frames:
            prev = self._positions
            # "at rest" as a camera can tell: no particle moved more than AT_REST metres since the last frame
            cloth_moved = prev is not None and f.positions is not prev and \
                float(np.max(np.abs(f.positions - prev))) > AT_REST
            if f.positions is not prev:
                self._positions = f.positions
                self._scene = camera.render(f.positions, world.faces, None, surface_offset=world.sim.radius)
            hand = None if f.hand is None else renderer.render(f.hand.pose, f.hand.wrist, f.hand.quat)
            self.visibility.append(renderer.visibility() if hand is not None else 0)
            seen = hand is not None and bool(hand.mask.any())  # any pixel of hand, arm or sleeve
            self.still_truth.append(not seen and not cloth_moved and not self._seen)
            self._seen = seen
            frame = compose(camera, self._scene, hand)
            depth = frame.depth if self.depth_noise is None else self.depth_noise(frame.depth)
            self.writer.add(frame.rgb, camera.depth_to_uint16(depth), frame.ir)

    def frame_truth(self) -> dict:
        """The ground truth's per-frame strings: `hand_visibility` (0 out of view, 1 partly, 2 fully)
        and `still_frames` (1 where the frame is truly still)."""
        return {"hand_visibility": "".join(str(v) for v in self.visibility),
                "still_frames": "".join("1" if v else "0" for v in self.still_truth)}


def record_episode(spec: EpisodeSpec, out: str | Path, overwrite: bool = False,
                   progress: Callable[[int], None] | None = None) -> dict:
    """Record one demonstration episode into the folder `out`; returns its summary.

    `progress` is called with the number of frames rendered since its last call.
    """
    world = ClothWorld(WorldConfig(camera=spec.camera), seed=spec.seed)
    world.set_state(crumpled(world, spec.seed))
    if spec.demonstrator == "seeing":
        seeing = SeeingDemonstrator.for_world(world, seed=spec.seed, max_actions=spec.max_actions)
        next_step = functools.partial(seeing.step, world)
    else:
        next_step = ScriptedDemonstrator(world, seed=spec.seed, max_actions=spec.max_actions).step
    rng = np.random.default_rng([spec.seed, 7])
    style = spec.style or HandStyle.random(rng)
    renderer = HandRenderer(world.camera, style)
    chor = Choreographer(world.camera, renderer.kinematics, rng, spec.timing, spec.leave_view)
    noise_rng = np.random.default_rng([spec.seed, 11])
    camera = world.camera
    substep_dt = world.config.sim.dt * RECORD_EVERY

    gt_actions: list[dict] = []
    stills: list[list[int]] = []
    noisy = spec.depth_noise and camera.config.depth_noise > 0
    frames_out = FrameEmitter.open(world, renderer, out, spec.timing.fps, overwrite, depth_noise=(
        lambda depth: depth + noise_rng.normal(0.0, camera.config.depth_noise, depth.shape).astype(np.float32))
        if noisy else None)
    writer = frames_out.writer

    def emit(frames: list[ScriptFrame]) -> None:
        frames_out.emit(frames)
        if progress is not None:
            progress(len(frames))

    history = [world.measure()]
    with frames_out.recording():
        last_hand: HandState | None = None
        still = chor.still(world.state.positions.copy(), writer.n_frames, last_hand)
        emit(still.frames)
        stills.append(list(still.still_before))
        while True:
            before = world.state.copy()
            action = next_step()  # the demonstrator chooses and executes it in the world
            if action is None:
                break
            after = world.state.positions.copy()
            history.append(world.measure())
            # replay the same action on a copy, keeping frames for the video (same simulation)
            replay = before.copy()
            result = pick_and_place(world.sim, replay, action.pick, action.place, action.grasp_width,
                                    record_every=RECORD_EVERY)
            script = chor.action(before.positions, result, after, writer.n_frames, substep_dt)
            emit(script.frames)
            last_hand = None if spec.leave_view else script.frames[-1].hand
            still = chor.still(after, writer.n_frames, last_hand)
            emit(still.frames)
            stills.append(list(still.still_before))
            gt_actions.append({
                "pick": _gt_point(camera, result.pick, action.pick),
                "place": _gt_point(camera, result.place, action.place),
                "grasp_width": action.grasp_width, "phase": action.phase,
                "pinch_close_frame": script.pinch_close, "pinch_open_frame": script.pinch_open,
                "observation_before": stills[-2], "observation_after": stills[-1],
                "missed_grasp": bool(result.missed),
                "metrics_after": history[-1].to_dict(),
            })
        best, success = episode_success(history)
        outcome = {"initial": history[0].to_dict(), "isc": max(m.coverage for m in history),
                   "best_iou": history[best].iou, "best_step": best, "success": success}
        ground_truth = {"seed": spec.seed, "actions": gt_actions, "still_intervals": stills, "outcome": outcome,
                        "hand": style.to_dict(), "frames": writer.n_frames, **frames_out.frame_truth(),
                        "note": ("frame intervals are [start, end); pixels are (u, v) in this recording; "
                                 "hand_visibility per frame: 0 out of view, 1 partly, 2 fully in view; still_frames per "
                                 "frame: 1 where no pixel of the hand or arm is in view and no cloth particle moved more "
                                 "than 0.5 mm since the last frame; "
                                 "still_intervals: the scripted pauses between actions")}
        metadata = {"kind": "synthetic", "generator": "handfold.synthetic", "seed": spec.seed,
                    "demonstrator": spec.demonstrator,
                    "max_actions": spec.max_actions, "timing": spec.timing.to_dict(),
                    "world": world.config.to_dict(), "hand": style.to_dict(),
                    "depth_noise": spec.depth_noise, "leave_view": spec.leave_view}
        writer.close(metadata=metadata, ground_truth=ground_truth)
    return {"path": str(out), "seed": spec.seed, "frames": writer.n_frames, "actions": len(gt_actions),
            "demonstration": outcome,
            "bytes": sum(p.stat().st_size for p in Path(out).iterdir())}


def _episode_name(k: int) -> str:
    return f"episode_{k:03d}"


def _complete(folder: Path, seed: int, demonstrator: str) -> bool:
    meta = folder / "recording.json"
    if not meta.exists():
        return False
    try:
        source = json.loads(meta.read_text())["source"]
        return source.get("seed") == seed and source.get("demonstrator", "oracle") == demonstrator
    except (ValueError, KeyError, AttributeError):
        return False


def _record_one(args: tuple) -> dict:
    spec, folder, overwrite = args
    return record_episode(spec, folder, overwrite=overwrite)


def run_recording_jobs(jobs: list[tuple[int, tuple]], record_one: Callable[[tuple], dict], workers: int,
                       desc: str, progress: bool) -> dict[int, dict]:
    """Run `record_one` on each (key, job) of `jobs`, in up to `workers` spawned processes
    (`record_one` must be a module-level function), with a progress bar; key -> its summary."""
    from tqdm import tqdm

    summaries: dict[int, dict] = {}
    bar = tqdm(total=len(jobs), desc=desc, unit="episode", disable=not progress)
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for (k, _), summary in zip(jobs, pool.imap(record_one, [j for _, j in jobs])):
                summaries[k] = summary
                bar.update(1)
    else:
        for k, job in jobs:
            summaries[k] = record_one(job)
            bar.update(1)
    bar.close()
    return summaries


def record_demonstrations(out: str | Path, episodes: int, seed: int = 0, validation: int | None = None,
                          max_actions: int = 15, workers: int = 1, overwrite: bool = False,
                          progress: bool = True, command: str | None = None,
                          demonstrator: str = DEFAULT_DEMONSTRATOR) -> dict:
    """Record `episodes` demonstrations (seeds `seed`, `seed`+1, ...) into `out`/episode_NNN.

    Episodes already complete with the same seed and demonstrator are kept (an interrupted run resumes); the last
    `validation` episodes (default: a third, as the paper's 10 + 5) are marked for validation in
    `out`/index.json, which is written last.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if demonstrator not in DEMONSTRATORS:
        raise ValueError(f"demonstrator must be one of {DEMONSTRATORS}, got {demonstrator!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_val = episodes // 3 if validation is None else validation
    if not 0 <= n_val < episodes:
        raise ValueError(f"validation must lie in [0, {episodes - 1}], got {n_val}")
    jobs, summaries = [], {}
    for k in range(episodes):
        folder = out / _episode_name(k)
        if not overwrite and _complete(folder, seed + k, demonstrator):
            summaries[k] = {"path": str(folder), "seed": seed + k, "skipped": True}
            continue
        spec = EpisodeSpec(seed=seed + k, max_actions=max_actions, demonstrator=demonstrator)
        jobs.append((k, (spec, folder, overwrite or folder.exists())))
    summaries.update(run_recording_jobs(jobs, _record_one, workers, "recording demonstrations", progress))
    index = {"format": "handfold-recordings", "command": command, "seed": seed, "demonstrator": demonstrator,
             "episodes": [{"name": _episode_name(k), "seed": seed + k,
                           "split": "validation" if k >= episodes - n_val else "train"} for k in range(episodes)]}
    write_json_atomic(out / "index.json", index)
    total = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"out": str(out), "episodes": episodes, "recorded": len(jobs), "bytes": total,
            "summaries": [summaries[k] for k in range(episodes)]}
