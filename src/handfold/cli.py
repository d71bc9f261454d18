"""The `handfold` command line: thin wrappers around the pipeline's stages.

    handfold course --out outputs        run every course notebook headless (papermill)
    handfold demonstrate --seed 3        one scripted demonstration in the cloth world
    handfold synthesize --episodes 15 --seed 0 --out data/recordings
                                         record rendered-hand demonstration videos
    handfold track RECORDING [--out episode.json]
                                         MediaPipe hand tracking -> pick-and-place episode
    handfold build-dataset EPISODES... --out DIR
                                         tracked episodes -> 64x64 dataset (.npz + manifest.json)
    handfold train --model picktoplace --data DIR --steps N --out CKPT
                                         train the network; best checkpoint CKPT, resumable
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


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
        papermill.execute_notebook(str(nb), str(out / nb.name), kernel_name="python3",
                                   parameters={"output_dir": str(out)}, cwd=str(nb.parent), progress_bar=False)
        print(f"[course] {nb.name} done in {time.time() - start:.0f} s -> {out / nb.name}", flush=True)
    return 0


def _demonstrate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .world import ClothWorld, ScriptedDemonstrator, crumpled, episode_success

    world = ClothWorld(seed=args.seed)
    world.set_state(crumpled(world, args.seed))
    demo = ScriptedDemonstrator(world, seed=args.seed, max_actions=args.max_actions)
    history = [world.measure()]
    actions = []
    with tqdm(total=args.max_actions, desc="demonstration", unit="action", file=sys.stderr) as bar:
        while (action := demo.step()) is not None:
            actions.append(action.to_dict())
            history.append(world.measure())
            bar.update(1)
    best, success = episode_success(history)
    summary = {
        "seed": args.seed,
        "actions": len(actions),
        "isc": max(h.coverage for h in history),
        "iou": history[best].iou,
        "success": success,
        "steps": [h.to_dict() for h in history],
        "episode_actions": actions,
    }
    if args.json:
        from .io import write_json_atomic

        write_json_atomic(args.json, summary, indent=2)
    print(json.dumps({k: summary[k] for k in ("seed", "actions", "isc", "iou", "success")}))
    return 0


def _synthesize(args: argparse.Namespace) -> int:
    from .synthetic import record_demonstrations

    command = "python -m handfold.synthetic " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in (("episodes", args.episodes), ("seed", args.seed),
                                                     ("out", args.out), ("max_actions", args.max_actions)))
    if args.validation is not None:
        command += f" --validation {args.validation}"
    try:
        summary = record_demonstrations(args.out, args.episodes, seed=args.seed, validation=args.validation,
                                        max_actions=args.max_actions, workers=args.workers,
                                        overwrite=args.overwrite, command=command)
    except (ValueError, OSError, RuntimeError) as err:
        print(f"handfold synthesize: {err}", file=sys.stderr)
        return 2
    print(json.dumps({k: summary[k] for k in ("out", "episodes", "recorded", "bytes")}))
    return 0


def _track(args: argparse.Namespace) -> int:
    import warnings
    from dataclasses import replace

    from .recording import RecordingError
    from .tracking import TrackerConfig, TrackingError, TrackingWarning, track_recording

    path = Path(args.recording)
    if not path.exists():
        print(f"handfold track: {path} does not exist", file=sys.stderr)
        return 2
    overrides = {"grasp_threshold": args.grasp, "release_threshold": args.release, "mode": args.mode}
    config = replace(TrackerConfig(), **{k: v for k, v in overrides.items() if v is not None})
    out = Path(args.out) if args.out else (path / "episode.json" if path.is_dir() else path.with_suffix(".episode.json"))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TrackingWarning)  # they are in the episode and printed below
            episode, _ = track_recording(path, config, progress=True, max_frames=args.max_frames)
    except (RecordingError, TrackingError, ValueError) as err:
        print(f"handfold track: {err}", file=sys.stderr)
        return 2
    episode.save(out)
    for note in episode.warnings:
        print(f"warning: {note}", file=sys.stderr)
    print(json.dumps({"episode": str(out), "steps": len(episode.steps),
                      "complete_steps": len(episode.complete_steps()), "warnings": len(episode.warnings)}))
    return 0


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
                         **{k: v for k, v in (("validation", args.validation), ("max_snap_px", args.max_snap))
                            if v is not None})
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

    if args.model != "picktoplace":
        print(f"handfold train: only --model picktoplace is trained here, got {args.model!r}", file=sys.stderr)
        return 2
    if not Path(args.data).is_dir():
        print(f"handfold train: dataset folder {args.data} does not exist (make it with build-dataset)", file=sys.stderr)
        return 2
    try:
        model = ModelConfig(architecture=args.model, width=args.width, depth=args.depth, skips=args.skips)
        config = TrainConfig(model=model, steps=args.steps, lr=args.lr, batch_size=args.batch_size,
                             validate_every=args.validate_every, validation_samples=args.validation_samples,
                             seed=args.seed)
        summary = train(args.data, args.out, config, device=args.device, resume=not args.restart)
    except (DatasetError, CheckpointError, ValueError, OSError) as err:
        print(f"handfold train: {err}", file=sys.stderr)
        return 2
    print(json.dumps({k: summary[k] for k in ("checkpoint", "steps", "final_loss", "best_val_error", "device")}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="handfold", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("course", help="run the course notebooks headless, in order")
    p.add_argument("--notebooks", default="notebooks", help="folder holding the numbered notebooks")
    p.add_argument("--out", default="outputs", help="folder for the executed notebooks and their files")
    p.set_defaults(func=_course)
    p = sub.add_parser("demonstrate", help="run the scripted demonstrator from a crumpled cloth")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-actions", type=int, default=15)
    p.add_argument("--json", help="write the episode (metrics per step, actions) to this file")
    p.set_defaults(func=_demonstrate)
    p = sub.add_parser("synthesize", help="record synthetic rendered-hand demonstration videos")
    p.add_argument("--episodes", type=int, default=15)
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode; the next ones count up")
    p.add_argument("--out", default="data/recordings")
    p.add_argument("--validation", type=int, help="episodes kept for validation (default: a third)")
    p.add_argument("--max-actions", type=int, default=15)
    p.add_argument("--workers", type=int, default=1, help="episodes recorded in parallel processes")
    p.add_argument("--overwrite", action="store_true", help="re-record episodes that already exist")
    p.set_defaults(func=_synthesize)
    p = sub.add_parser("track", help="track the hand in a recording and extract its pick-and-place actions")
    p.add_argument("recording", help="a recording folder or a plain video file")
    p.add_argument("--out", help="episode JSON to write (default: RECORDING/episode.json)")
    p.add_argument("--grasp", type=float, help="grasp threshold (default: the measured one)")
    p.add_argument("--release", type=float, help="release threshold")
    p.add_argument("--mode", choices=["normalized", "pixels"], help="normalised (default) or the paper's pixels")
    p.add_argument("--max-frames", type=int, help="track only the first N frames")
    p.set_defaults(func=_track)
    p = sub.add_parser("build-dataset", help="turn tracked episodes into the 64x64 training dataset")
    p.add_argument("episodes", nargs="+", help="episode JSON files made by `handfold track`")
    p.add_argument("--out", required=True, help="dataset folder to write (manifest.json, train.npz, validation.npz)")
    p.add_argument("--validation", type=int, help="episodes (the last by name) kept for validation (default 5)")
    p.add_argument("--augment", type=int, help="samples per action, the original included (default 20)")
    p.add_argument("--max-snap", type=float, help="drop actions snapped further than this (64x64 px, default 8)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder")
    p.set_defaults(func=_build_dataset)
    p = sub.add_parser("train", help="train the PickToPlace network on a built dataset")
    p.add_argument("--model", default="picktoplace", choices=["picktoplace", "pickplace"])
    p.add_argument("--data", required=True, help="dataset folder made by `handfold build-dataset`")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--out", required=True, help="best checkpoint to write (CKPT.last.pt, .log.jsonl, .json beside)")
    p.add_argument("--width", type=int, default=16, help="channels of the first U-Net level")
    p.add_argument("--depth", type=int, default=3, help="U-Net levels (halvings of the resolution)")
    p.add_argument("--skips", action="store_true", help="keep the U-Net skip connections (the paper removed them)")
    p.add_argument("--lr", type=float, default=1e-4)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--validate-every", type=int, default=500)
    p.add_argument("--validation-samples", type=int, default=32, help="validation observations scored (0 = all)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", help="cpu or cuda (default: cuda when present)")
    p.add_argument("--restart", action="store_true", help="ignore CKPT.last.pt and start over")
    p.set_defaults(func=_train)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
