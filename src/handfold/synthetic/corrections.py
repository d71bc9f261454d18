"""Correction recordings: the demonstrator shows its move on the cloths a learned policy leaves.

Ten demonstrations show the seeing demonstrator's own cloths; a student that imitates them makes
cloths of its own, which no demonstration shows (docs/design.md section 6, "Labels on the student's
own states"). A correction recording is what a person would film beside a robot: the student
(a PickToPlace checkpoint) runs from a crumpled cloth, and at each of its turns the person first
shows, with their hand, the move they would make on the cloth as it lies. Then either that move
stands (with probability `CorrectionSpec.keep_demonstrated`) or the cloth is put back as it was and
the student makes its own move: the video shows the cloth change with no hand in view (the robot
is not drawn), so the tracker finds no pinch there and the recording's actions are the person's
alone. The student's long moves (folds, over `CorrectionSpec.fold_move_px`) are always made; when
one leaves a once-folded cloth from a nearly smooth one (the person's visible coverage at least
`handover_from` before it and within `handover_range` after it), the person makes the second fold
on the student's fold and the recording ends. When the person would fold (its coverage rule met on
the student's cloth), it makes both folds and the recording ends.

Every decision is the seeing demonstrator's on the camera's frames (noise-free, as the
demonstrations'); the student decides on the noisy frame, as in the evaluation. The recording is
tracked and built into a dataset exactly as a demonstration recording is (`handfold track`,
`handfold build-dataset`); its `ground_truth.json` adds the student's moves (`robot_moves`), which
only tests and benchmarks read.
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..dataset.observation import ObservationError
from ..io import file_sha256, write_json_atomic
from ..world import ClothWorld, SeeingDemonstrator, crumpled
from ..world.config import CameraConfig, WorldConfig
from ..world.physics import SimulationError
from ..world.seeing import View
from .choreography import Choreographer, Timing
from .generate import RECORD_EVERY, RECORDING_CAMERA, FrameEmitter, _gt_point, run_recording_jobs
from .hand import HandStyle
from .scene import HandRenderer

#: The demonstrator's action budget in a correction recording: high enough that only its coverage
#: rule makes it fold (a budget forces folds on cloths not yet smooth).
DEMONSTRATOR_BUDGET = 40
#: The recording folders' names, from the crumpled seed: correction_SEED. A dataset names an episode
#: by its recording's folder, so rounds recorded on disjoint seeds can be built together; the names
#: sort before the demonstrations' episode_NNN, so `handfold build-dataset --validation 5` keeps the
#: demonstrations' last five for validation.
NAME = "correction_{}"
#: The `generator` a correction recording's metadata names.
GENERATOR = "handfold.synthetic.corrections"


@dataclass(frozen=True)
class CorrectionSpec:
    """One correction recording: the crumpled start's seed, the student's checkpoint, and the rules
    above (the student's turns, the share of demonstrated moves that stand, what counts as a fold
    and when the person takes over a student's fold)."""

    seed: int
    checkpoint: str
    visits: int = 15
    keep_demonstrated: float = 0.3
    fold_move_px: float = 20.0
    handover_from: float = 0.8
    handover_range: tuple[float, float] = (0.4, 0.65)
    camera: CameraConfig = RECORDING_CAMERA
    timing: Timing = Timing()
    style: HandStyle | None = None  # None: drawn from the seed

    def __post_init__(self) -> None:
        if self.visits < 1:
            raise ValueError(f"visits must be >= 1, got {self.visits}")
        if not 0.0 <= self.keep_demonstrated <= 1.0:
            raise ValueError(f"keep_demonstrated must lie in [0, 1], got {self.keep_demonstrated}")
        low, high = self.handover_range
        if not 0.0 <= low <= high:
            raise ValueError(f"handover_range must be (low, high) with 0 <= low <= high, got {self.handover_range}")


def _decide(person: SeeingDemonstrator, view: View):
    """The person's next action for `view`; None when finished or when the view shows no cloth."""
    try:
        return person.decide(view)
    except ObservationError:
        return None


def record_corrections(spec: CorrectionSpec, out: str | Path, overwrite: bool = False, policy=None,
                       progress: Callable[[int], None] | None = None) -> dict:
    """Record one correction episode into the folder `out`; returns its summary.

    `policy` may pass the student already loaded (from `spec.checkpoint`); `progress` is called with
    the number of frames rendered since its last call.
    """
    from ..evaluation.methods import load_policy

    student_sha256 = file_sha256(spec.checkpoint)
    if policy is None:
        policy = load_policy("picktoplace", spec.checkpoint)
    with _one_thread():
        return _record(spec, out, overwrite, policy, student_sha256, progress)


@contextmanager
def _one_thread():
    """torch and OpenCV on one thread while a recording is made, as in an evaluation worker, so that
    the student's decisions (and with them the recording) do not depend on how many run side by side."""
    import cv2
    import torch

    threads, cv_threads = torch.get_num_threads(), cv2.getNumThreads()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        cv2.setNumThreads(cv_threads)


def _record(spec: CorrectionSpec, out, overwrite: bool, policy, student_sha256: str, progress) -> dict:
    """`record_corrections`' work, with the student loaded."""
    from ..evaluation.methods import policy_record

    world = ClothWorld(WorldConfig(camera=spec.camera), seed=spec.seed)
    world.set_state(crumpled(world, spec.seed))
    person = SeeingDemonstrator.for_world(world, seed=spec.seed, max_actions=DEMONSTRATOR_BUDGET)
    rng = np.random.default_rng([spec.seed, 7])
    style = spec.style or HandStyle.random(rng)
    renderer = HandRenderer(world.camera, style)
    chor = Choreographer(world.camera, renderer.kinematics, rng, spec.timing, True)  # the hand leaves each time
    turns = np.random.default_rng([spec.seed, 13])
    camera = world.camera
    substep_dt = world.config.sim.dt * RECORD_EVERY
    frames_out = FrameEmitter.open(world, renderer, out, spec.timing.fps, overwrite)
    writer = frames_out.writer
    gt_actions: list[dict] = []
    robot_moves: list[dict] = []
    stills: list[list[int]] = []

    def emit(frames) -> None:
        frames_out.emit(frames)
        if progress is not None:
            progress(len(frames))

    def look() -> tuple[View, float]:
        view = View.of(world.render(noise=False))
        mask, height = person.grid.read(view)
        return view, person.coverage(mask, height)

    def still() -> None:
        script = chor.still(world.state.positions.copy(), writer.n_frames, None)
        emit(script.frames)
        stills.append(list(script.still_before))

    def demonstrate(action, visit: int, coverage: float, stands: bool) -> bool:
        """The person's move, performed by the hand and executed in the world, then a still view;
        False (nothing recorded, the cloth as it was) when the move would make the simulation diverge."""
        before = world.state.positions.copy()
        try:
            result = world.pick_and_place(action.pick, action.place, action.grasp_width, record_every=RECORD_EVERY)
        except SimulationError:
            return False
        script = chor.action(before, result, world.state.positions.copy(), writer.n_frames, substep_dt)
        emit(script.frames)
        still()
        gt_actions.append({
            "pick": _gt_point(camera, result.pick, action.pick), "place": _gt_point(camera, result.place, action.place),
            "grasp_width": action.grasp_width, "phase": action.phase, "visit": visit, "stands": stands,
            "visible_coverage_before": coverage,
            "pinch_close_frame": script.pinch_close, "pinch_open_frame": script.pinch_open,
            "observation_before": stills[-2], "observation_after": stills[-1],
            "missed_grasp": bool(result.missed), "metrics_after": world.measure().to_dict()})
        return True

    ending = "visits used"
    with frames_out.recording():
        still()
        for visit in range(spec.visits):
            view, coverage = look()
            intended = _decide(person, view)
            if intended is None:
                ending = "the person finished, or saw no cloth"
                break
            if intended.phase != "smooth":  # the person would fold this cloth: both folds, then the end
                ending = "the person's fold would make the simulation diverge"
                if demonstrate(intended, visit, coverage, True):
                    person.advance(intended)
                    ending = "the person folded once"
                    view, coverage = look()
                    second = _decide(person, view)
                    if second is not None and demonstrate(second, visit, coverage, True):
                        person.advance(second)
                        ending = "the person folded"
                break
            try:
                student = policy.act(world.render(noise=True), camera)
            except ObservationError as err:
                ending = f"the student could not act: {err}"
                break
            move_px = float(np.linalg.norm(np.asarray(student.decision.place, float)
                                           - np.asarray(student.decision.pick, float)))
            long_move = move_px > spec.fold_move_px
            stands = not long_move and bool(turns.random() < spec.keep_demonstrated)
            state = world.state.copy()
            if not demonstrate(intended, visit, coverage, stands):
                ending = "the person's move would make the simulation diverge"
                break
            if stands:
                person.advance(intended)
                continue
            world.set_state(state)
            record, pick, place = policy_record(world, student)
            try:
                world.pick_and_place(pick, place, float(student.grasp_width))
            except SimulationError:
                ending = "the student's move would make the simulation diverge"
                break
            jump = writer.n_frames
            still()
            after_view, after_coverage = look()
            robot_moves.append({**record, "visit": visit, "move_px": move_px, "frame": jump,
                                "visible_coverage_before": coverage, "visible_coverage_after": after_coverage,
                                "metrics_after": world.measure().to_dict()})
            low, high = spec.handover_range
            if long_move and coverage >= spec.handover_from and low <= after_coverage <= high:
                person.take_over_second_fold()
                second = _decide(person, after_view)
                ending = "the student folded; the person's second fold would not go"
                if second is not None and demonstrate(second, visit, after_coverage, True):
                    ending = "the person folded the student's fold again"
                break
        ground_truth = {"seed": spec.seed, "actions": gt_actions, "robot_moves": robot_moves,
                        "still_intervals": stills, "ending": ending, "hand": style.to_dict(),
                        "frames": writer.n_frames, **frames_out.frame_truth(),
                        "note": ("a correction recording (handfold.synthetic.corrections): actions are the person's, "
                                 "performed by the hand; robot_moves are the student's, drawn as the cloth changing "
                                 "with no hand in view at frame `frame`; frame intervals are [start, end); pixels "
                                 "are (u, v) in this recording")}
        metadata = {"kind": "synthetic", "generator": GENERATOR, "seed": spec.seed, "demonstrator": "seeing",
                    "student": {"checkpoint": str(spec.checkpoint), "sha256": student_sha256}, **_settings(spec),
                    "timing": spec.timing.to_dict(), "world": world.config.to_dict(), "hand": style.to_dict()}
        writer.close(metadata=metadata, ground_truth=ground_truth)
    return {"path": str(out), "seed": spec.seed, "frames": writer.n_frames, "actions": len(gt_actions),
            "robot_moves": len(robot_moves), "ending": ending}


def _settings(spec: CorrectionSpec) -> dict:
    """The settings a recording's metadata holds and a resumed run must match (as JSON gives them back)."""
    return {"visits": spec.visits, "keep_demonstrated": spec.keep_demonstrated, "fold_move_px": spec.fold_move_px,
            "handover_from": spec.handover_from, "handover_range": list(spec.handover_range)}


def _complete(folder: Path, spec: CorrectionSpec, sha256: str) -> bool:
    """Whether `folder` holds a finished correction recording of `spec` (seed, settings) by this student."""
    meta = folder / "recording.json"
    if not meta.exists():
        return False
    try:
        source = json.loads(meta.read_text())["source"]
        return (source.get("generator") == GENERATOR and source.get("seed") == spec.seed
                and source.get("student", {}).get("sha256") == sha256
                and all(source.get(key) == value for key, value in _settings(spec).items()))
    except (ValueError, KeyError, AttributeError):
        return False


def _record_one(args: tuple) -> dict:
    """One recording of a set (a worker process's job)."""
    spec, folder, overwrite = args
    return record_corrections(spec, folder, overwrite=overwrite)


def record_correction_set(out: str | Path, checkpoint: str | Path, episodes: int, seed: int, visits: int = 15,
                          keep_demonstrated: float = 0.3, workers: int = 1, overwrite: bool = False,
                          progress: bool = True, command: str | None = None) -> dict:
    """Record `episodes` correction recordings (seeds `seed`, `seed`+1, ...) into `out`/correction_SEED.

    Recordings already complete for the same seed and student checkpoint are kept (an interrupted
    run resumes, unless the settings differ); `out`/index.json, written last, lists them (their split
    is "train": a student's cloths validate nothing about the demonstrations, and `handfold
    build-dataset` validates on the names that sort last, the demonstrations' episode_NNN).
    """
    from ..models import load_checkpoint

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    load_checkpoint(checkpoint, "picktoplace")  # a clear error before anything is recorded
    sha = file_sha256(checkpoint)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs, summaries = [], {}
    for k in range(episodes):
        folder = out / NAME.format(seed + k)
        spec = CorrectionSpec(seed=seed + k, checkpoint=str(checkpoint), visits=visits,
                              keep_demonstrated=keep_demonstrated)
        if not overwrite and _complete(folder, spec, sha):
            summaries[k] = {"path": str(folder), "seed": seed + k, "skipped": True}
            continue
        jobs.append((k, (spec, folder, overwrite or folder.exists())))
    summaries.update(run_recording_jobs(jobs, _record_one, workers, "recording corrections", progress))
    index = {"format": "handfold-recordings", "kind": "corrections", "command": command, "seed": seed,
             "demonstrator": "seeing", "student": {"checkpoint": str(checkpoint), "sha256": sha},
             "episodes": [{"name": NAME.format(seed + k), "seed": seed + k, "split": "train"} for k in range(episodes)]}
    write_json_atomic(out / "index.json", index)
    return {"out": str(out), "episodes": episodes, "recorded": len(jobs),
            "summaries": [summaries[k] for k in range(episodes)]}
