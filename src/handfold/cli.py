"""The `handfold` command line: thin wrappers around the pipeline's stages.

    handfold course --out outputs        run every course notebook headless (papermill)
    handfold demonstrate --seed 3        one scripted demonstration in the cloth world
    handfold synthesize --episodes 15 --seed 0 --out data/recordings
                                         record rendered-hand demonstration videos
    handfold record-corrections --checkpoint CKPT --episodes 60 --seed 63000 --out DIR
                                         the demonstrator's moves on the cloths a student leaves (videos)
    handfold track RECORDING [--out episode.json]
                                         MediaPipe hand tracking -> pick-and-place episode
    handfold import-realsense FILE --out DIR
                                         a RealSense SDK recording (.db3, or .bag) -> recording folder
    handfold build-dataset EPISODES... --out DIR
                                         tracked episodes -> 64x64 dataset (.npz + manifest.json)
    handfold train --model picktoplace --data DIR --steps N --out CKPT
                                         train the network; best checkpoint CKPT, resumable
    handfold evaluate --method picktoplace --task full --runs 5 --json OUT
                                         closed-loop episodes in the cloth world -> the paper's metrics
    handfold ablate no_negatives [--steps N] [--out outputs/ablations]
                                         retrain PickToPlace one parameter away, and evaluate it
    handfold calibrate --out calibration.json
                                         fit the pixel -> robot map from simulated clicks; residuals
    handfold plan --pick U V --place U V --dry-run
                                         the robot's pick-and-place plan for two camera pixels
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

from .checks import distinct_outputs, option, output_file
from .io import shipped_data

#: What a recording folder holds (handfold.recording); `track --out` may write none of them.
RECORDING_FILES = ("rgb.mp4", "depth.npz", "depth", "ir.mp4", "camera.json", "recording.json", "timestamps.csv",
                   "ground_truth.json")

#: The demonstrators `demonstrate` and `synthesize` can run, and the default (the one that made the
#: shipped recordings); as handfold.synthetic's DEMONSTRATORS and DEFAULT_DEMONSTRATOR, kept here so
#: that parsing the command line imports no simulator.
DEMONSTRATOR_CHOICES = ("seeing", "oracle")
DEFAULT_DEMONSTRATOR = "seeing"


def _refuse(command: str, err: Exception | str) -> int:
    print(f"handfold {command}: {err}", file=sys.stderr)
    return 2


def _unwritable(path: str | None, what: str) -> OSError | None:
    """Why the output `path` (if given) cannot be written, checked before any work starts; None if
    it can (its folder is made when missing)."""
    try:
        if path is not None:
            output_file(path, what)
    except OSError as err:
        return err
    return None


def _save_or_keep(command: str, path: str | Path, save: Callable[[Path], object], result: dict) -> int:
    """Save a finished command's result with `save`; if that fails, keep `result` (JSON) in a rescue
    file in the temporary folder and say where, so the work is not lost. 0 when saved, 1 otherwise."""
    from .io import write_json_atomic

    try:
        save(Path(path))
        return 0
    except OSError as err:
        problem = f"could not write {path} ({err})"
    try:
        rescue = write_json_atomic(Path(tempfile.gettempdir()) / f"handfold-{command}-{os.getpid()}.json", result)
    except OSError:
        print(f"handfold {command}: {problem}; the result follows on stdout", file=sys.stderr)
        print(json.dumps(result))
        return 1
    print(f"handfold {command}: {problem}; the result is kept in {rescue}", file=sys.stderr)
    return 1


def _course(args: argparse.Namespace) -> int:
    import papermill

    notebooks = sorted(Path(args.notebooks).glob("[0-9][0-9]_*.ipynb"))
    if not notebooks:
        print(f"no numbered notebooks found in {args.notebooks!r}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for nb in notebooks:
        start = time.time()
        print(f"[course] running {nb.name} ...", flush=True)
        # a cell that never answers (seen once: an idle kernel and a client still waiting) fails
        # after cell_timeout seconds instead of hanging the whole run
        papermill.execute_notebook(str(nb), str(out / nb.name), kernel_name="python3",
                                   parameters={"output_dir": str(out.resolve())}, cwd=str(nb.parent),
                                   progress_bar=_cell_progress(nb.name), execution_timeout=args.cell_timeout or None)
        print(f"[course] {nb.name} done in {time.time() - start:.0f} s -> {out / nb.name}", flush=True)
    return 0


class _Lines:
    """A file for tqdm that turns its carriage-return updates into whole lines (for a log file)."""

    def __init__(self, stream) -> None:
        self.stream = stream

    def write(self, text: str) -> None:
        text = text.replace("\r", "").strip()
        if text:
            self.stream.write(f"[course] {text}\n")

    def flush(self) -> None:
        self.stream.flush()


def _cell_progress(name: str) -> dict:
    """papermill's progress bar over a notebook's cells: which cell, how long so far. On a terminal
    it updates in place; into a log, one line a minute at most (tqdm's default is ten a second)."""
    piped = not sys.stdout.isatty()
    return {"desc": f"{name}", "file": _Lines(sys.stdout) if piped else sys.stdout, "mininterval": 60.0 if piped else 1.0,
            "bar_format": "{desc}: cell {n_fmt}/{total_fmt}, {elapsed} so far", "leave": not piped}


def _demonstrate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .world import ClothWorld, ScriptedDemonstrator, SeeingDemonstrator, crumpled, episode_success

    if (problem := _unwritable(args.json, "--json")) is not None:
        return _refuse("demonstrate", problem)
    world = ClothWorld(seed=args.seed)
    world.set_state(crumpled(world, args.seed))
    if args.demonstrator == "seeing":
        step = functools.partial(SeeingDemonstrator.for_world(world, seed=args.seed, max_actions=args.max_actions).step,
                                 world)
    else:
        step = ScriptedDemonstrator(world, seed=args.seed, max_actions=args.max_actions).step
    history = [world.measure()]
    actions = []
    with tqdm(total=args.max_actions, desc="demonstration", unit="action", file=sys.stderr) as bar:
        while (action := step()) is not None:
            actions.append(action.to_dict())
            history.append(world.measure())
            bar.update(1)
    best, success = episode_success(history)
    summary = {
        "seed": args.seed,
        "demonstrator": args.demonstrator,
        "actions": len(actions),
        "isc": max(h.coverage for h in history),
        "iou": history[best].iou,
        "success": success,
        "steps": [h.to_dict() for h in history],
        "episode_actions": actions,
    }
    rc = 0
    if args.json:
        from .io import write_json_atomic

        rc = _save_or_keep("demonstrate", args.json, lambda path: write_json_atomic(path, summary, indent=2), summary)
    print(json.dumps({k: summary[k] for k in ("seed", "demonstrator", "actions", "isc", "iou", "success")}))
    return rc


def _record_corrections(args: argparse.Namespace) -> int:
    from .models import CheckpointError
    from .synthetic.corrections import record_correction_set

    command = (f"handfold record-corrections --checkpoint {args.checkpoint} --episodes {args.episodes} "
               f"--seed {args.seed} --visits {args.visits} --keep {args.keep} --out {args.out}")
    try:
        summary = record_correction_set(args.out, args.checkpoint, args.episodes, args.seed, visits=args.visits,
                                        keep_demonstrated=args.keep, workers=args.workers,
                                        overwrite=args.overwrite, command=command)
    except (ValueError, OSError, RuntimeError, CheckpointError) as err:
        return _refuse("record-corrections", err)
    actions = sum(s.get("actions", 0) for s in summary["summaries"])
    print(json.dumps({"out": summary["out"], "episodes": summary["episodes"], "recorded": summary["recorded"],
                      "demonstrated_actions": actions}))
    return 0


def _synthesize(args: argparse.Namespace) -> int:
    from .synthetic import record_demonstrations

    command = "python -m handfold.synthetic " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in (("episodes", args.episodes), ("seed", args.seed),
                                                     ("out", args.out), ("max_actions", args.max_actions),
                                                     ("demonstrator", args.demonstrator)))
    if args.validation is not None:
        command += f" --validation {args.validation}"
    try:
        summary = record_demonstrations(args.out, args.episodes, seed=args.seed, validation=args.validation,
                                        max_actions=args.max_actions, workers=args.workers,
                                        demonstrator=args.demonstrator,
                                        overwrite=args.overwrite, command=command)
    except (ValueError, OSError, RuntimeError) as err:
        print(f"handfold synthesize: {err}", file=sys.stderr)
        return 2
    print(json.dumps({k: summary[k] for k in ("out", "episodes", "recorded", "bytes")}))
    return 0


def _track(args: argparse.Namespace) -> int:
    import warnings
    from dataclasses import replace

    from .io import write_json_atomic
    from .recording import RecordingError, TruncatedVideoError
    from .tracking import TrackerConfig, TrackingError, TrackingWarning, track_recording

    path = Path(args.recording)
    if not path.exists():
        print(f"handfold track: {path} does not exist", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else (path / "episode.json" if path.is_dir() else path.with_suffix(".episode.json"))
    inputs = [path / name for name in RECORDING_FILES] if path.is_dir() else [path]
    try:
        distinct_outputs({"episode": out}, inputs)
        _check_replaceable(out, "handfold-episode", "a handfold episode")
        output_file(out, "the episode")
    except (ValueError, OSError) as err:
        return _refuse("track", err)
    overrides = {"grasp_threshold": args.grasp, "release_threshold": args.release, "mode": args.mode,
                 "mirror": False if args.no_mirror else None}
    try:
        config = replace(TrackerConfig(), **{k: v for k, v in overrides.items() if v is not None})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TrackingWarning)  # they are in the episode and printed below
            episode, _ = track_recording(path, config, progress=True, max_frames=args.max_frames,
                                         allow_truncated=args.allow_truncated)
    except TruncatedVideoError as err:  # refused, but what was tracked is kept
        kept = write_json_atomic(Path(tempfile.gettempdir()) / f"handfold-track-{os.getpid()}.json",
                                 err.result.to_dict())
        return _refuse("track", f"{err}; the episode of the frames there are is kept in {kept}")
    except (RecordingError, TrackingError, ValueError) as err:
        return _refuse("track", err)
    rc = _save_or_keep("track", out, episode.save, episode.to_dict())
    for note in episode.warnings:
        print(f"warning: {note}", file=sys.stderr)
    if rc == 0:
        print(json.dumps({"episode": str(out), "steps": len(episode.steps),
                          "complete_steps": len(episode.complete_steps()), "warnings": len(episode.warnings)}))
    return rc


def _import_realsense(args: argparse.Namespace) -> int:
    import warnings

    from .realsense import RealSenseUnavailable, RealSenseWarning, import_realsense
    from .recording import RecordingError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RealSenseWarning)  # they are in the notes, printed below
            source = import_realsense(args.file, args.out, overwrite=args.overwrite, distance=args.distance,
                                      table_size=args.table_size)
    except (RecordingError, RealSenseUnavailable, ValueError, OSError) as err:
        return _refuse("import-realsense", err)
    for note in source["notes"]:
        print(f"warning: {note}", file=sys.stderr)
    print(json.dumps({"out": source["out"], "frames": source["frames_played"]["color"],
                      "depth_frames": source["depth_frames_paired"], "infrared": source["infrared"] is not None,
                      "distance_m": source["distance_m"]["value"], "device": source["device"].get("name")}))
    return 0


def _check_replaceable(out: Path, file_format: str, what: str) -> None:
    """Refuse to overwrite an existing file that is not one this command writes (its JSON "format"
    is not `file_format`): someone's notes.json, a checkpoint."""
    if not out.is_file():
        return
    try:
        data = json.loads(out.read_text())
    except (OSError, ValueError):
        data = None
    if not isinstance(data, dict) or data.get("format") != file_format:
        raise FileExistsError(f"{out} exists and is not {what}; refusing to overwrite it "
                              "(delete it or choose another --out)")


def _build_dataset(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from .dataset import AugmentConfig, DatasetConfig, DatasetError, build_dataset

    missing = [p for p in args.episodes if not Path(p).is_file()]
    if missing:
        print(f"handfold build-dataset: episode files not found: {missing}", file=sys.stderr)
        return 2
    try:
        augment = replace(AugmentConfig(), **({} if args.augment is None else {"factor": args.augment}))
        config = replace(DatasetConfig(augment=augment), seed=args.seed,
                         **{k: v for k, v in (("validation", args.validation), ("max_snap_px", args.max_snap),
                                              ("min_move_px", args.min_move)) if v is not None})
        manifest = build_dataset(args.episodes, args.out, config, overwrite=args.overwrite, progress=True)
    except (DatasetError, ValueError, OSError) as err:
        print(f"handfold build-dataset: {err}", file=sys.stderr)
        return 2
    for d in manifest["dropped"]:
        print(f"dropped: {d['episode']} step {d['step']}: {d['reason']}", file=sys.stderr)
    counts = manifest["counts"]
    print(json.dumps({"out": str(args.out), "train_samples": counts["train"]["samples"],
                      "validation_samples": counts["validation"]["samples"],
                      "actions": counts["train"]["actions"] + counts["validation"]["actions"],
                      "dropped_actions": counts["dropped_actions"], "content_sha256": manifest["content_sha256"]}))
    return 0


def _train(args: argparse.Namespace) -> int:
    from .dataset import DatasetError
    from .models import CheckpointError, ModelConfig
    from .training import TrainConfig, train

    if not Path(args.data).is_dir():
        print(f"handfold train: dataset folder {args.data} does not exist (make it with build-dataset)", file=sys.stderr)
        return 2
    try:
        output_file(args.out, "the checkpoint")
        model = ModelConfig(architecture=args.model, width=args.width, depth=args.depth, skips=args.skips,
                            context=args.context, coverage=args.coverage)
        options = {} if args.negatives is None else {"negative_ratio": args.negatives}
        if args.edge_negatives:
            options["edge_negatives"] = args.edge_negatives
        config = TrainConfig.for_model(model, steps=args.steps, lr=args.lr, batch_size=args.batch_size,
                                       fold_repeats=args.fold_repeats, lr_schedule=args.lr_schedule,
                                       average=args.average,
                                       validate_every=args.validate_every,
                                       validation_samples=args.validation_samples, seed=args.seed,
                                       precision=args.precision, select_on=args.select_on, **options)
        summary = train(args.data, args.out, config, device=args.device, resume=not args.restart)
    except (DatasetError, CheckpointError, ValueError, OSError) as err:
        print(f"handfold train: {err}", file=sys.stderr)
        return 2
    print(json.dumps({k: summary[k] for k in ("checkpoint", "steps", "final_loss", "best_val_error", "select_on",
                                              "device")}))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from .evaluation import evaluate, save_evaluation
    from .models import CheckpointError

    if (problem := _unwritable(args.json, "--json")) is not None:
        return _refuse("evaluate", problem)
    try:
        checkpoints = [args.checkpoint] if args.checkpoint else sorted((shipped_data() / "checkpoints").glob("*"))
        distinct_outputs({"--json": args.json} if args.json else {}, checkpoints)
    except ValueError as err:
        return _refuse("evaluate", err)
    try:
        evaluation = evaluate(args.method, args.task, runs=args.runs, configurations=args.configurations,
                              steps=args.steps, seed=args.seed, checkpoint=args.checkpoint, workers=args.workers,
                              pick_rule=args.pick_rule, score_window=args.score_window, first_run=args.first_run)
    except (CheckpointError, ValueError, OSError) as err:
        print(f"handfold evaluate: {err}", file=sys.stderr)
        return 2
    summary = evaluation.to_dict()
    rc = _save_or_keep("evaluate", args.json, lambda path: save_evaluation(path, evaluation), summary) if args.json else 0
    print(json.dumps({k: summary[k] for k in ("task", "method", "pick_rule", "score_window", "first_run", "episodes",
                                               "successes", "success_rate", "success_interval_95", "iou_mean",
                                               "isc_mean")}))
    return rc


def _simulated_calibration(world, arm, noise_px: float, seed: int, grid: int = 5):
    from .robot import calibration_targets, fit_calibration, simulate_clicks

    targets = calibration_targets(arm.pose, world.config.table, grid=grid)
    return fit_calibration(simulate_clicks(world.camera, arm.pose, targets, noise_px, seed), targets)


def _calibrate(args: argparse.Namespace) -> int:
    from .robot import CalibrationError, SimulatedArm
    from .world import ClothWorld

    from .robot.calibration import CALIBRATION_FORMAT

    if (problem := _unwritable(args.out, "--out")) is not None:
        return _refuse("calibrate", problem)
    try:
        _check_replaceable(Path(args.out), CALIBRATION_FORMAT, "a handfold calibration")
    except OSError as err:
        return _refuse("calibrate", err)
    world = ClothWorld(seed=args.seed)
    try:
        calibration = _simulated_calibration(world, SimulatedArm(world), args.noise, args.seed, args.grid)
    except (CalibrationError, ValueError) as err:
        print(f"handfold calibrate: {err}", file=sys.stderr)
        return 2
    rc = _save_or_keep("calibrate", args.out, calibration.save, calibration.to_dict())
    if rc:
        return rc
    print(json.dumps({"out": str(args.out), "points": len(calibration.pixels), "table_z": calibration.table_z,
                      "rms_mm": round(calibration.rms_mm, 3), "max_mm": round(calibration.max_mm, 3)}))
    return 0


def _plan(args: argparse.Namespace) -> int:
    from .robot import (Calibration, SimulatedArm, SimulatedCamera, choose_grasp_width, dry_run, execute_plan,
                        path_clearance, plan_pick_and_place)
    from .world import NARROW_GRASP, WIDE_GRASP, ClothWorld, crumpled

    world = ClothWorld(seed=args.seed)
    world.set_state(crumpled(world, args.seed))
    arm, camera = SimulatedArm(world), SimulatedCamera(world)
    try:
        calibration = (Calibration.load(args.calibration) if args.calibration
                       else _simulated_calibration(world, arm, 1.0, args.seed))
        frame = camera.capture()
        width = {"narrow": NARROW_GRASP, "wide": WIDE_GRASP}.get(args.width)
        if width is None:
            width = choose_grasp_width(frame, world.camera, args.pick, args.place)
        plan = plan_pick_and_place(calibration.pixel_to_robot(args.pick), calibration.pixel_to_robot(args.place),
                                   width, table_z=calibration.table_z,
                                   clearance=path_clearance(frame, world.camera, args.pick, args.place))
        if args.dry_run:
            print(dry_run(plan, arm.workspace))
            return 0
        before = world.measure()
        contact = execute_plan(plan, arm, arm.workspace)
    except (ValueError, OSError, RuntimeError) as err:
        print(f"handfold plan: {err}", file=sys.stderr)
        return 2
    print(plan.describe())
    print(json.dumps({"contact": None if contact is None else contact.round(4).tolist(),
                      "grasped_particles": int(arm.last_grasp.size), "before": before.to_dict(),
                      "after": world.measure().to_dict()}))
    return 0


def _ablate(args: argparse.Namespace) -> int:
    from .evaluation.ablations import run_from_arguments

    return run_from_arguments(args)


#: argparse types of the options every command shares: a seed (>= 0, what NumPy's generators take),
#: a count of things (>= 1) and an index (>= 0)
_SEED = option(int, minimum=0)
_COUNT = option(int, minimum=1)
_INDEX = option(int, minimum=0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="handfold", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("course", help="run the course notebooks headless, in order")
    p.add_argument("--notebooks", default="notebooks", help="folder holding the numbered notebooks")
    p.add_argument("--out", default="outputs", help="folder for the executed notebooks and their files")
    p.add_argument("--cell-timeout", type=option(float, minimum=0), default=3600.0,
                   help="seconds a notebook cell may run before the course stops with an error (0: no limit)")
    p.set_defaults(func=_course)
    p = sub.add_parser("demonstrate", help="run a demonstrator from a crumpled cloth")
    p.add_argument("--seed", type=_SEED, default=0)
    p.add_argument("--max-actions", type=_COUNT, default=15)
    p.add_argument("--demonstrator", choices=DEMONSTRATOR_CHOICES, default=DEFAULT_DEMONSTRATOR,
                   help="seeing (default; made the shipped recordings): acts on camera frames alone; "
                        "oracle: the privileged planner that reads the particles and looks ahead")
    p.add_argument("--json", help="write the episode (metrics per step, actions) to this file")
    p.set_defaults(func=_demonstrate)
    p = sub.add_parser("synthesize", help="record synthetic rendered-hand demonstration videos")
    p.add_argument("--episodes", type=_COUNT, default=15)
    p.add_argument("--seed", type=_SEED, default=0, help="seed of the first episode; the next ones count up")
    p.add_argument("--out", default="data/recordings")
    p.add_argument("--validation", type=option(int, minimum=0), help="episodes kept for validation (default: a third)")
    p.add_argument("--max-actions", type=_COUNT, default=15)
    p.add_argument("--workers", type=_COUNT, default=1, help="episodes recorded in parallel processes")
    p.add_argument("--overwrite", action="store_true", help="re-record episodes that already exist")
    p.add_argument("--demonstrator", choices=DEMONSTRATOR_CHOICES, default=DEFAULT_DEMONSTRATOR,
                   help="seeing (default; made the shipped recordings): acts on camera frames alone; "
                        "oracle: the privileged planner that reads the particles")
    p.set_defaults(func=_synthesize)
    p = sub.add_parser("record-corrections",
                       help="record the demonstrator's moves, by hand, on the cloths a PickToPlace student leaves")
    p.add_argument("--checkpoint", required=True, help="the student: a PickToPlace checkpoint")
    p.add_argument("--episodes", type=_COUNT, default=60)
    p.add_argument("--seed", type=_SEED, default=63000, help="crumpled seed of the first recording; the next count up")
    p.add_argument("--out", required=True, help="folder for the correction_SEED recordings and index.json")
    p.add_argument("--visits", type=_COUNT, default=15, help="the student's turns per recording")
    p.add_argument("--keep", type=option(float, minimum=0, maximum=1), default=0.3,
                   help="share of the demonstrated pulls that stand (the student's move is made otherwise)")
    p.add_argument("--workers", type=_COUNT, default=1, help="recordings made in parallel processes")
    p.add_argument("--overwrite", action="store_true", help="re-record recordings that already exist")
    p.set_defaults(func=_record_corrections)
    p = sub.add_parser("track", help="track the hand in a recording and extract its pick-and-place actions")
    p.add_argument("recording", help="a recording folder or a plain video file")
    p.add_argument("--out", help="episode JSON to write (default: RECORDING/episode.json)")
    p.add_argument("--grasp", type=option(float, above=0), help="grasp threshold (default: the measured one)")
    p.add_argument("--release", type=option(float, above=0), help="release threshold")
    p.add_argument("--mode", choices=["normalized", "pixels"], help="normalised (default) or the paper's pixels")
    p.add_argument("--max-frames", type=_COUNT, help="track only the first N frames")
    p.add_argument("--no-mirror", action="store_true",
                   help="read each frame once, not also mirrored (about 25%% faster, less accurate)")
    p.add_argument("--allow-truncated", action="store_true",
                   help="track a plain video that decodes to far fewer frames than its container declares "
                        "(cut short), instead of refusing it")
    p.set_defaults(func=_track)
    p = sub.add_parser("import-realsense", help="turn a RealSense SDK recording (.db3, or an older .bag) into a "
                                                "recording folder (needs pip install 'handfold[realsense]')")
    p.add_argument("file", help="the .db3 file (or an older SDK's .bag) the RealSense Viewer or SDK recorded")
    p.add_argument("--out", required=True, help="recording folder to write (rgb.mp4, depth.npz, ir.mp4, ...)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing recording folder")
    p.add_argument("--distance", type=option(float, above=0),
                   help="the camera's height over the table, metres (default: the median depth of the first frame)")
    p.add_argument("--table-size", type=option(float, above=0),
                   help="side of the square workspace table, metres (default 0.40)")
    p.set_defaults(func=_import_realsense)
    p = sub.add_parser("build-dataset", help="turn tracked episodes into the 64x64 training dataset")
    p.add_argument("episodes", nargs="+", help="episode JSON files made by `handfold track`")
    p.add_argument("--out", required=True, help="dataset folder to write (manifest.json, train.npz, validation.npz)")
    p.add_argument("--validation", type=option(int, minimum=0), help="episodes (the last by name) kept for validation (default 5)")
    p.add_argument("--augment", type=_COUNT, help="samples per action, the original included (default 20)")
    p.add_argument("--max-snap", type=option(float, minimum=0), help="drop actions snapped further than this (64x64 px, default 8)")
    p.add_argument("--min-move", type=option(float, minimum=0),
                   help="drop actions that move the cloth less than this (64x64 px, default 3; 0 keeps all)")
    p.add_argument("--seed", type=_SEED, default=0)
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder")
    p.set_defaults(func=_build_dataset)
    p = sub.add_parser("train", help="train the PickToPlace network (or the Pick+Place baseline) on a built dataset")
    p.add_argument("--model", default="picktoplace", choices=["picktoplace", "pickplace"],
                   help="picktoplace (the paper's network) or pickplace (the baseline)")
    p.add_argument("--data", required=True, help="dataset folder made by `handfold build-dataset`")
    p.add_argument("--steps", type=_COUNT, default=2000)
    p.add_argument("--out", required=True, help="best checkpoint to write (CKPT.last.pt, .log.jsonl, .json beside)")
    p.add_argument("--width", type=_COUNT, default=16, help="channels of the first U-Net level")
    p.add_argument("--depth", type=option(int, minimum=0, maximum=6), default=3, help="U-Net levels (halvings of the resolution)")
    p.add_argument("--skips", action="store_true", help="keep the U-Net skip connections (the paper removed them)")
    p.add_argument("--context", action="store_true",
                   help="add the whole-view branch at the U-Net's bottleneck (ModelConfig.context): "
                        "every pixel's output sees how the whole cloth lies")
    p.add_argument("--coverage", action="store_true",
                   help="give the network the cloth's visible coverage as one more input channel "
                        "(ModelConfig.coverage), the cue the demonstrator folds by")
    p.add_argument("--lr", type=option(float, above=0), default=1e-4)
    p.add_argument("--lr-schedule", default="constant", choices=["constant", "cosine"],
                   help="constant (the paper's) or cosine: the rate falls from --lr to 0 over --steps")
    p.add_argument("--average", type=option(float, minimum=0), default=0.0,
                   help="decay per step of a moving average of the weights, which is then what is validated and "
                        "kept (e.g. 0.999; default 0: the weights of the step itself)")
    p.add_argument("--batch-size", type=_COUNT, default=16)
    p.add_argument("--validate-every", type=_COUNT, default=500)
    p.add_argument("--validation-samples", type=option(int, minimum=0), default=32, help="validation observations scored (0 = all)")
    p.add_argument("--negatives", type=option(float, minimum=0, maximum=1),
                   help="share of negative picks per batch (default 0.5 for picktoplace; 0 = the no-negatives "
                        "ablation; pickplace takes none)")
    p.add_argument("--edge-negatives", type=option(float, minimum=0, maximum=1), default=0.0,
                   help="share of the negative picks drawn along the cloth's outline, where demonstrated picks lie "
                        "(default 0: anywhere on the cloth, as the paper)")
    p.add_argument("--fold-repeats", type=_COUNT, default=1,
                   help="times each fold sample (a move over 25 px of 64, training.FOLD_LABEL_PX) appears per epoch, "
                        "against once for a smoothing pull (default 1, as the paper)")
    p.add_argument("--seed", type=_SEED, default=0)
    p.add_argument("--precision", default="float32", choices=["float32", "bfloat16"],
                   help="bfloat16: forward pass under bfloat16 autocast, ~1.5x faster on CPUs with AMX")
    p.add_argument("--select-on", default="val_error", choices=["val_error", "val_place_given_pick"],
                   help="what picks the best checkpoint: the full selection's validation error, or "
                        "(picktoplace) the place error given the demonstrated pick on every validation sample")
    p.add_argument("--device", help="cpu or cuda (default: cuda when present)")
    p.add_argument("--restart", action="store_true", help="ignore CKPT.last.pt and start over")
    p.set_defaults(func=_train)
    p = sub.add_parser("evaluate", help="run a method closed-loop in the cloth world with the paper's protocol")
    p.add_argument("--method", required=True, help="human (the seeing demonstrator), picktoplace, pickplace, random, oracle (the privileged "
                        "planner), or the diagnostics human_pick (the demonstrator's pick, PickToPlace's place), "
                        "human_pick_smooth (the same for the pulls only; the demonstrator folds), human_fold "
                        "(PickToPlace smooths, the demonstrator folds) and human_smooth (the demonstrator smooths, "
                        "PickToPlace folds)")
    p.add_argument("--task", default="full", help="full (from the crumpled configurations), smooth, or heldout "
                                                  "(each run from its own crumpled seed no demonstration uses)")
    p.add_argument("--runs", type=_COUNT, default=5, help="runs per initial configuration")
    p.add_argument("--first-run", type=_INDEX, default=0,
                   help="number of each configuration's first run (default 0, the tables' starts; e.g. 100 for "
                        "starts no table reports, to tune a rule on)")
    p.add_argument("--configurations", type=int, nargs="+", choices=[0, 1, 2],
                   help="full task: which of 0 1 2 (default all)")
    p.add_argument("--steps", type=_COUNT, default=15, help="actions per episode")
    p.add_argument("--seed", type=_SEED, default=0)
    p.add_argument("--checkpoint", help="learned methods: checkpoint file (default data/checkpoints/ARCHITECTURE.pt: "
                   "picktoplace.pt for picktoplace and the human_ diagnostics, pickplace.pt for pickplace)")
    p.add_argument("--workers", type=_COUNT, help="episodes run in parallel processes (default: one per core)")
    p.add_argument("--pick-rule", choices=["coarse-to-fine", "neighbourhood", "exhaustive"],
                   help="picktoplace: the best pick found coarse-to-fine (the default), the pick whose 5x5 "
                        "neighbourhood scores best, or every pick scored and the best taken")
    p.add_argument("--score-window", type=_COUNT,
                   help="picktoplace: a pick scores its place map's best mean probability over this odd square "
                        "(default 9; 1: the map's peak, the paper's rule)")
    p.add_argument("--json", help="write the evaluation (summary and every episode's record) to this file")
    p.set_defaults(func=_evaluate)
    p = sub.add_parser("ablate", help="build, train and evaluate ablations of the shipped PickToPlace")
    p.add_argument("variants", nargs="+", help="no_negatives, no_augmentation, ground_truth_actions, "
                                               "demonstrations_5 / _10 / _15, or shipped (the reference)")
    p.add_argument("--out", default="outputs/ablations", help="one folder per variant is made here")
    p.add_argument("--steps", type=_COUNT, help="training steps (default: the shipped checkpoint's)")
    p.add_argument("--runs", type=_COUNT, default=5, help="evaluation runs per initial configuration")
    p.add_argument("--tasks", nargs="+", default=["full", "smooth"], help="evaluation tasks")
    p.add_argument("--base-checkpoint", default=str(shipped_data() / "checkpoints" / "picktoplace.pt"),
                   help="the checkpoint whose training recipe the variants change")
    p.add_argument("--episodes", default=str(shipped_data() / "episodes"), help="folder of tracked episode JSON files")
    p.add_argument("--recordings", default=str(shipped_data() / "recordings"),
                   help="folder of recordings (for ground truth)")
    p.add_argument("--workers", type=_COUNT, help="evaluation episodes run in parallel (default: one per core)")
    p.set_defaults(func=_ablate)
    p = sub.add_parser("calibrate", help="fit the camera pixel -> robot XY map from simulated clicks")
    p.add_argument("--out", required=True, help="calibration JSON to write")
    p.add_argument("--grid", type=option(int, minimum=2), default=5, help="touch points per side of the table (grid x grid)")
    p.add_argument("--noise", type=option(float, minimum=0), default=1.0, help="click noise, camera pixels (standard deviation)")
    p.add_argument("--seed", type=_SEED, default=0)
    p.set_defaults(func=_calibrate)
    p = sub.add_parser("plan", help="plan (and run on the simulated arm) one pick-and-place given as camera pixels")
    p.add_argument("--pick", type=option(float), nargs=2, required=True, metavar=("U", "V"), help="pick pixel")
    p.add_argument("--place", type=option(float), nargs=2, required=True, metavar=("U", "V"), help="place pixel")
    p.add_argument("--width", choices=["auto", "narrow", "wide"], default="auto",
                   help="grasp width: the paper's heuristic (auto), 7 mm or 3 cm")
    p.add_argument("--calibration", help="calibration JSON (default: fitted from simulated clicks)")
    p.add_argument("--seed", type=_SEED, default=0, help="the crumpled cloth of the simulated world")
    p.add_argument("--dry-run", action="store_true", help="check and print the plan; move nothing")
    p.set_defaults(func=_plan)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .quiet import library_noise_filtered, restore_environment, sparse_progress_when_piped

    args = build_parser().parse_args(argv)
    changed = sparse_progress_when_piped()  # before any stage imports tqdm
    try:
        with library_noise_filtered():
            return args.func(args)
    finally:
        restore_environment(changed)


if __name__ == "__main__":
    raise SystemExit(main())
