"""Ablations a researcher would ask for, each one parameter away from the shipped PickToPlace.

    run_ablation(ABLATIONS["no_negatives"], "outputs/ablations")
    handfold ablate no_negatives --out outputs/ablations [--steps N] [--runs 5]   (see `handfold ablate -h`)

A `Variant` changes one thing in the pipeline that made the shipped checkpoint:

- ``no_negatives``: no negative picks in the batches (`TrainConfig.negative_ratio` 0);
- ``no_augmentation``: each action once, unaugmented (`AugmentConfig.factor` 1);
- ``ground_truth_actions``: the dataset built from the synthetic recordings' true picks, places and
  still intervals instead of what hand tracking extracted (`ground_truth_episode`);
- ``demonstrations_5`` / ``demonstrations_10`` / ``demonstrations_15``: the first N demonstrations
  (by name) for training, the same 5 validation demonstrations. 15 needs 20 recordings: the course
  ships 15 (10 + 5 for validation, as the paper).

Everything else (network, training budget, seed) is the shipped checkpoint's own `train_config`, so
a variant differs from the shipped model only where it says. Each variant builds its dataset,
trains, and runs the evaluation protocol; `ablation.json` in its folder holds all three.

Only this module reads the recordings' ground truth, and only for the ``ground_truth_actions``
variant: the tracker and the dataset never do.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Sequence

from ..io import shipped_data, write_json_atomic

#: Where the course's tracked episodes, recordings and shipped checkpoint are (relative to the repository).
EPISODES_DIR = shipped_data() / "episodes"
RECORDINGS_DIR = shipped_data() / "recordings"
BASE_CHECKPOINT = shipped_data() / "checkpoints" / "picktoplace.pt"
ACTION_SOURCES = ("tracked", "ground_truth")


def ground_truth_episode(recording: str | Path):
    """The `handfold.tracking.Episode` a perfect tracker would extract from a synthetic recording:
    the true pick and place pixels and pinch frames, and the true still intervals, from its
    ground_truth.json. The observation before an action is the last frame of the still interval
    before it, the one after the first frame of the interval after it (the cloth is at rest in both)."""
    from ..recording import load_ground_truth, read_metadata
    from ..tracking import Episode, Step

    recording = Path(recording)
    truth = load_ground_truth(recording)
    camera, _ = read_metadata(recording)
    steps = []
    for action in truth["actions"]:
        before, after = [int(v) for v in action["observation_before"]], [int(v) for v in action["observation_after"]]
        steps.append(Step(pick=[float(v) for v in action["pick"]["pixel"]],
                          place=[float(v) for v in action["place"]["pixel"]],
                          grasp_frame=int(action["pinch_close_frame"]), release_frame=int(action["pinch_open_frame"]),
                          pick_frame=int(action["pinch_close_frame"]), place_frame=int(action["pinch_open_frame"]),
                          observation_before=before[1] - 1, observation_after=after[0],
                          before_interval=before, after_interval=after, confidence=1.0))
    return Episode(recording=str(recording), image_size=[camera.height, camera.width], steps=steps,
                   still_intervals=[list(r) for r in truth["still_intervals"]],
                   config={"source": "ground_truth.json"}, n_frames=int(truth["frames"]))


def write_ground_truth_episodes(recordings: Sequence[str | Path], out: str | Path) -> list[Path]:
    """`ground_truth_episode` of each recording, saved as out/<recording name>.json."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return [ground_truth_episode(r).save(out / f"{Path(r).name}.json") for r in recordings]


@dataclass(frozen=True)
class Variant:
    """One ablation: what differs from the shipped PickToPlace (None = as shipped)."""

    name: str
    actions: str = "tracked"  # "tracked" (hand tracking) or "ground_truth" (the recordings' truth)
    demonstrations: int = 10  # training demonstrations: the first N by name
    validation: int = 5  # validation demonstrations: the last ones by name
    augment_factor: int | None = None  # samples per action (1 = no augmentation); None: as shipped (20)
    negative_ratio: float | None = None  # share of negatives per batch (0 = none); None: as shipped

    def __post_init__(self) -> None:
        if self.actions not in ACTION_SOURCES:
            raise ValueError(f"actions must be one of {ACTION_SOURCES}, got {self.actions!r}")
        if not (isinstance(self.demonstrations, int) and self.demonstrations >= 1):
            raise ValueError(f"demonstrations must be an integer >= 1, got {self.demonstrations!r}")
        if not (isinstance(self.validation, int) and self.validation >= 1):
            raise ValueError(f"validation must be an integer >= 1, got {self.validation!r}")


#: The ablations, by name; "shipped" is the reference (the shipped checkpoint's recipe, retrained).
ABLATIONS: dict[str, Variant] = {v.name: v for v in (
    Variant("shipped"),
    Variant("no_negatives", negative_ratio=0.0),
    Variant("no_augmentation", augment_factor=1),
    Variant("ground_truth_actions", actions="ground_truth"),
    Variant("demonstrations_5", demonstrations=5),
    Variant("demonstrations_10", demonstrations=10),
    Variant("demonstrations_15", demonstrations=15),
)}


def variant_episodes(variant: Variant, episodes_dir: str | Path = EPISODES_DIR,
                     recordings_dir: str | Path = RECORDINGS_DIR, work_dir: str | Path | None = None) -> list[Path]:
    """The episode files a variant's dataset is built from: the first `demonstrations` and the last
    `validation` by name, tracked (episodes_dir) or from the ground truth (written to work_dir)."""
    if variant.actions == "tracked":
        files = sorted(Path(episodes_dir).glob("*.json"))
        source = f"tracked episodes in {episodes_dir}"
    else:
        if work_dir is None:
            raise ValueError("ground-truth episodes need a work_dir to be written to")
        recordings = sorted(p for p in Path(recordings_dir).iterdir() if (p / "ground_truth.json").is_file())
        files = write_ground_truth_episodes(recordings, Path(work_dir) / "ground_truth_episodes")
        source = f"recordings with ground truth in {recordings_dir}"
    need = variant.demonstrations + variant.validation
    if len(files) < need:
        raise ValueError(f"variant {variant.name!r} needs {variant.demonstrations} training + {variant.validation} "
                         f"validation demonstrations, but there are {len(files)} {source}; record and track "
                         f"more (handfold synthesize --episodes {need - len(files)} --seed {len(files)} ..., "
                         f"then handfold track)")
    return files[:variant.demonstrations] + files[-variant.validation:]


def build_variant_dataset(variant: Variant, out: str | Path, episodes_dir: str | Path = EPISODES_DIR,
                          recordings_dir: str | Path = RECORDINGS_DIR, seed: int = 0, progress: bool = False) -> dict:
    """Build the variant's dataset into `out` (replacing an earlier one); returns its manifest."""
    from ..dataset import AugmentConfig, DatasetConfig, build_dataset

    out = Path(out)
    files = variant_episodes(variant, episodes_dir, recordings_dir, out.parent)
    augment = AugmentConfig() if variant.augment_factor is None else AugmentConfig(factor=variant.augment_factor)
    config = DatasetConfig(validation=variant.validation, seed=seed, augment=augment)
    return build_dataset(files, out, config, overwrite=True, progress=progress)


def base_train_config(checkpoint: str | Path = BASE_CHECKPOINT):
    """The `TrainConfig` the shipped checkpoint was trained with (saved in it)."""
    from ..models import read_checkpoint
    from ..training import TrainConfig

    data = read_checkpoint(checkpoint)
    if "train_config" not in data:
        raise ValueError(f"checkpoint {checkpoint} does not say how it was trained (no train_config)")
    return TrainConfig.from_dict(data["train_config"])


def variant_train_config(variant: Variant, base, steps: int | None = None):
    """`base` with the variant's change (and `steps`, if given, for a shorter run)."""
    changes = {} if variant.negative_ratio is None else {"negative_ratio": float(variant.negative_ratio)}
    if steps is not None:
        changes["steps"] = int(steps)
    return replace(base, **changes)


def run_ablation(variant: Variant, out: str | Path, steps: int | None = None, runs: int = 5,
                 tasks: Sequence[str] = ("full", "smooth"), episodes_dir: str | Path = EPISODES_DIR,
                 recordings_dir: str | Path = RECORDINGS_DIR, base_checkpoint: str | Path = BASE_CHECKPOINT,
                 workers: int | None = None, eval_steps: int = 15, progress: bool = True) -> dict:
    """Build, train and evaluate one variant in out/<name>/; returns (and writes as ablation.json)
    the dataset counts, the training summary and the evaluation summaries (records in the JSON)."""
    from ..training import train
    from .protocol import evaluate_protocol

    folder = Path(out) / variant.name
    folder.mkdir(parents=True, exist_ok=True)
    manifest = build_variant_dataset(variant, folder / "dataset", episodes_dir, recordings_dir, progress=progress)
    config = variant_train_config(variant, base_train_config(base_checkpoint), steps)
    training = train(folder / "dataset", folder / "picktoplace.pt", config, resume=False, progress=progress)
    results = evaluate_protocol(["picktoplace"], tasks, runs=runs, steps=eval_steps,
                                checkpoints={"picktoplace": training["checkpoint"]}, workers=workers,
                                progress=progress)
    summary = {"variant": asdict(variant), "dataset": {"counts": manifest["counts"],
                                                       "content_sha256": manifest["content_sha256"]},
               "training": {k: training[k] for k in ("steps", "final_loss", "best_val_error", "seconds", "checkpoint")},
               "train_config": config.to_dict(),
               "evaluation": {task: {k: v for k, v in by_method["picktoplace"].to_dict().items() if k != "records"}
                              for task, by_method in results.items()}}
    write_json_atomic(folder / "ablation.json", {**summary, "records": {
        task: by_method["picktoplace"].to_dict()["records"] for task, by_method in results.items()}})
    return summary


def run_from_arguments(args: argparse.Namespace) -> int:
    """`handfold ablate`: run the variants named; one JSON summary line per variant on stdout."""
    from ..dataset import DatasetError
    from ..models import CheckpointError

    unknown = [v for v in args.variants if v not in ABLATIONS]
    if unknown:
        print(f"handfold ablate: unknown variants {unknown}; valid: {', '.join(ABLATIONS)}", file=sys.stderr)
        return 2
    blocked = [p for p in (Path(args.out), *Path(args.out).parents) if p.exists() and not p.is_dir()]
    if blocked:
        print(f"handfold ablate: --out {args.out}: {blocked[0]} is a file, not a folder", file=sys.stderr)
        return 2
    for name in args.variants:
        try:
            summary = run_ablation(ABLATIONS[name], args.out, args.steps, args.runs, args.tasks, args.episodes,
                                   args.recordings, args.base_checkpoint, args.workers)
        except (CheckpointError, DatasetError, ValueError, OSError) as err:
            print(f"handfold ablate {name}: {err}", file=sys.stderr)
            return 2
        print(json.dumps({"variant": name, "best_val_error": summary["training"]["best_val_error"],
                          **{task: {k: e[k] for k in ("success_rate", "success_interval_95", "iou_mean", "isc_mean")}
                             for task, e in summary["evaluation"].items()}}))
    return 0
