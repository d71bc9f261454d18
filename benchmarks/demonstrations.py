"""Success against the number of training demonstrations: the figure the paper could not afford.

    python benchmarks/demonstrations.py [--counts 5 10 20 40] [--work outputs/demonstrations]
        [--steps 4000] [--smooth-runs 10] [--heldout-runs 10] [--workers 2]
        [--json data/evaluations/demonstrations.json]

Recordings are cheap in the cloth world, so this asks what the paper could only guess: how does
PickToPlace improve with more demonstrations? Every point of the curve is the whole pipeline:

1. **Record** the extra demonstrations the shipped 15 lack: `max(counts) - 10` more, with the seeing
   demonstrator, from crumpled seeds `--seed` on (default 100-129; no recording, evaluation, tuning
   run or benchmark of the project uses them), into `WORK/extra/extra_SEED` (already complete ones
   are kept, so an interrupted run resumes; a recording does not say which `SeeingSettings` made
   it, so delete `WORK` after the demonstrator changes, or old demonstrations are reused).
2. **Track** each with MediaPipe, as `handfold track` does (`WORK/episodes/extra_SEED.json`).
3. **Build** one dataset per count: the training episodes are the first `count` of the shipped
   training episodes (episode_000-009) followed by the extra ones; the validation split is always
   the shipped validation episodes (episode_010-014), so every point is scored on the same 57
   held-out actions.
4. **Train** PickToPlace with one recipe for every count (the shipped recipe at `--steps` steps),
   one thread each, two at a time.
5. **Evaluate**: the place given the demonstrated pick on the validation split (share within 3 px,
   per phase), and closed loop on the smooth task (`--smooth-runs` starts) and the held-out
   crumpled task (`--heldout-runs` seeds no demonstration used).

Writes the curve (JSON, no pickle) to `--json` and prints it as the last line of stdout. Notebook 04
plots `data/evaluations/demonstrations.json` when it is there. On a 2-core CPU with the defaults
(2026-12-20): recording the 30 extra demonstrations took about 22 min on one worker, and tracking
them, the datasets, trainings and evaluations 40 min (the `seconds` the JSON records; it counts
only what that run did, not what it found done already). The 10-demonstration point trains on the
shipped dataset with the shipped recipe, as `handfold train` does. Networks trained alike on one
machine are bit-identical; on another, float rounding makes them differ (docs/design.md, section 6).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from handfold.dataset import DatasetConfig, assign_splits

ROOT = Path(__file__).resolve().parents[1]


def _shipped_split(episodes: Path = ROOT / "data" / "episodes") -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The shipped training and validation episodes (names), split by the dataset's own rule."""
    split = assign_splits([p.stem for p in episodes.glob("*.json")], DatasetConfig().validation)
    return (tuple(n for n, s in sorted(split.items()) if s == "train"),
            tuple(n for n, s in sorted(split.items()) if s == "validation"))


SHIPPED_TRAIN, SHIPPED_VALIDATION = _shipped_split()


def _shown(path: Path) -> str:
    """`path` relative to the repository when it lies inside it (what the written curve records)."""
    path = path.resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _record_one(args: tuple[str, int]) -> str:
    from handfold.synthetic import record_demonstrations

    extra, seed = Path(args[0]), args[1]
    staging = extra.parent / f"staging_{seed}"
    shutil.rmtree(staging, ignore_errors=True)
    record_demonstrations(staging, 1, seed=seed, validation=0, progress=False)
    os.replace(staging / "episode_000", extra / f"extra_{seed}")
    shutil.rmtree(staging, ignore_errors=True)
    return str(extra / f"extra_{seed}")


def record_extra(work: Path, seeds: list[int], workers: int) -> list[Path]:
    """The extra recordings `WORK/extra/extra_SEED` (seeing demonstrator), recorded where missing;
    each lands under its own name when it is complete, so an interrupted run resumes."""
    extra = work / "extra"
    extra.mkdir(parents=True, exist_ok=True)
    missing = [s for s in seeds if not (extra / f"extra_{s}" / "recording.json").is_file()]
    with ProcessPoolExecutor(workers) as pool:
        for done in pool.map(_record_one, [(str(extra), s) for s in missing]):
            _log(f"  recorded {done}")
    return [extra / f"extra_{s}" for s in seeds]


def _track_one(args: tuple[str, str]) -> str:
    from handfold.tracking import track_to_file

    recording, out = args
    track_to_file(recording, out)
    return out


def track_extra(work: Path, recordings: list[Path], workers: int) -> list[Path]:
    """`WORK/episodes/NAME.json` for every recording, tracked where missing."""
    episodes = work / "episodes"
    episodes.mkdir(parents=True, exist_ok=True)
    jobs = [(str(r), str(episodes / f"{r.name}.json")) for r in recordings
            if not (episodes / f"{r.name}.json").is_file()]
    with ProcessPoolExecutor(workers) as pool:
        for out in pool.map(_track_one, jobs):
            _log(f"  tracked {out}")
    return [episodes / f"{r.name}.json" for r in recordings]


def curve_episodes(count: int, extra: list[Path], shipped: Path = ROOT / "data" / "episodes"
                   ) -> tuple[list[Path], dict[str, str]]:
    """The episode files of the `count`-demonstration point and their split: the first `count` of the
    shipped training episodes followed by `extra`, for training; the shipped validation episodes,
    always, for validation. Raises ValueError when fewer than `count` training episodes exist."""
    train = [shipped / f"{n}.json" for n in SHIPPED_TRAIN][:count] + list(extra)[:max(0, count - len(SHIPPED_TRAIN))]
    if len(train) < count:
        raise ValueError(f"{count} training demonstrations asked for, {len(train)} available")
    split = {p.stem: "train" for p in train} | {n: "validation" for n in SHIPPED_VALIDATION}
    return train + [shipped / f"{n}.json" for n in SHIPPED_VALIDATION], split


def build(work: Path, count: int, extra: list[Path]) -> Path:
    """`WORK/dataset_COUNT`: the dataset of the `count`-demonstration point (`curve_episodes`)."""
    from handfold.dataset import build_dataset

    files, split = curve_episodes(count, extra)
    out = work / f"dataset_{count}"
    build_dataset(files, out, split=split, overwrite=True)
    return out


def _train_one(args: tuple[str, str, int]) -> dict:
    """One network, the shipped PickToPlace's own training config at `steps` steps, one thread."""
    from dataclasses import replace

    import torch

    torch.set_num_threads(1)
    from handfold.evaluation.ablations import base_train_config
    from handfold.training import train

    data, out, steps = args
    config = replace(base_train_config(ROOT / "data" / "checkpoints" / "picktoplace.pt"), steps=steps)
    return train(data, out, config, progress=False)


def evaluate_point(checkpoint: Path, dataset: Path, smooth_runs: int, heldout_runs: int, workers: int) -> dict:
    """Place given pick on validation (per phase) and closed-loop success of one checkpoint."""
    from handfold.evaluation import evaluate
    from handfold.evaluation.diagnostics import place_given_pick, place_rows

    rows = place_rows(place_given_pick(checkpoint, dataset, splits=("validation",), progress=False))
    point = {"place_within_3px": {r["phase"]: r["within"] for r in rows}}
    for task, runs in (("smooth", smooth_runs), ("heldout", heldout_runs)):
        if runs:
            ev = evaluate("picktoplace", task, runs=runs, checkpoint=str(checkpoint), workers=workers, progress=False)
            point[task] = {"successes": ev.successes, "episodes": len(ev.records), "iou_mean": ev.iou_mean,
                           "isc_mean": ev.isc_mean, "score_window": ev.score_window}
    return point


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--counts", type=int, nargs="+", default=[5, 10, 20, 40])
    parser.add_argument("--seed", type=int, default=100, help="crumpled seed of the first extra recording")
    parser.add_argument("--work", default=str(ROOT / "outputs" / "demonstrations"))
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--smooth-runs", type=int, default=10)
    parser.add_argument("--heldout-runs", type=int, default=10)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", help="also write the curve to this file")
    args = parser.parse_args()
    if min(args.counts) < 1 or args.steps < 1 or args.workers < 1:
        parser.error("--counts, --steps and --workers must be >= 1")
    from handfold.models import read_checkpoint

    started = time.perf_counter()
    work = Path(args.work)
    n_extra = max(0, max(args.counts) - len(SHIPPED_TRAIN))
    seeds = [args.seed + k for k in range(n_extra)]
    _log(f"recording {n_extra} extra demonstrations (seeds {seeds[:1]}..) where missing ...")
    extra = track_extra(work, record_extra(work, seeds, args.workers), args.workers)
    datasets = {c: build(work, c, extra) for c in args.counts}
    _log(f"training {len(datasets)} networks ({args.steps} steps each) ...")
    jobs = [(str(d), str(work / f"picktoplace_{c}.pt"), args.steps) for c, d in datasets.items()]
    with ProcessPoolExecutor(min(args.workers, len(jobs))) as pool:
        summaries = dict(zip(datasets, pool.map(_train_one, jobs)))
    points = []
    for count, dataset in datasets.items():
        _log(f"evaluating the network trained on {count} demonstrations ...")
        manifest = json.loads((dataset / "manifest.json").read_text())
        checkpoint = work / f"picktoplace_{count}.pt"
        point = {"demonstrations": count, "train_actions": manifest["counts"]["train"]["actions"],
                 "dataset_sha256": manifest["content_sha256"], "best_step": int(read_checkpoint(checkpoint)["step"]),
                 "train_seconds": summaries[count]["seconds"]}
        point.update(evaluate_point(checkpoint, dataset, args.smooth_runs,
                                    args.heldout_runs, args.workers))
        points.append(point)
        _log(f"  {json.dumps(point)}")
    out = {"points": points, "validation_episodes": list(SHIPPED_VALIDATION), "extra_seeds": seeds,
           "seconds": time.perf_counter() - started, "cores": os.cpu_count(),
           "parameters": {**vars(args), "work": _shown(work), "json": args.json and _shown(Path(args.json))}}
    if args.json:
        from handfold.io import write_text_atomic

        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.json, json.dumps(out, indent=1) + "\n")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
