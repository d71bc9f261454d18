"""Training PickToPlace (and the Pick+Place baseline): Adam, BCE with logits on Gaussian heatmaps (torch).

    train("outputs/dataset", "outputs/picktoplace.pt", TrainConfig(steps=2000))

writes next to the checkpoint `out`:

    out                  the best checkpoint so far (lowest validation error)
    out.last.pt          the latest state: model, optimizer, RNG states, step, best error (resume)
    out.log.jsonl        one JSON object per logged step (loss) and per validation
    out.json             the run's config, data hash and final figures

As the paper's code: Adam lr 1e-4, batch 16, BCE with logits against a Gaussian at the place,
half of each batch a negative pick with an all-zero target (`PickPlaceDataset` makes them),
validation every `validate_every` steps (the rate constant unless `lr_schedule` is "cosine"; with
`average`, what is validated and kept is a moving average of the weights). Validation error = mean
over validation samples of the squared pixel error of the full pick-and-place selection (`PickToPlacePolicy` with
`ExhaustiveSearch(validation_stride)`, 2 as the paper): |pick - demonstrated pick|^2 + |place - demonstrated place|^2
in 64x64 pixels^2. PickToPlace is also scored on its place given the demonstrated pick, over every
validation sample (`place_given_pick_error`, one forward pass each); `select_on` says which figure
picks the best checkpoint. The full selection's error charges a whole corner-to-corner distance for
choosing another, equally good, pick, and on a few dozen samples it is noise; the place given the
pick is what the network is trained to predict.

The Pick+Place baseline trains with the same loop, data and budget: its two output channels are
fitted to Gaussians at the demonstrated pick and place (BCE with logits, summed), from the
observation alone; it has no pick input, so negatives mean nothing to it and `negative_ratio` must
be 0 (`TrainConfig.for_model` sets it). Its validation error is that of `PickPlacePolicy`.

Batches are a pure function of (seed, step): each epoch a seeded permutation of the training
samples, cut into full batches, with the dataset's negatives drawn for that epoch. So a run stopped
and resumed from `out.last.pt` gives the same weights as an uninterrupted run (bit for bit on CPU).
"""

from __future__ import annotations

import json
import math
import sys
import time
import warnings
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import torch
from torch.nn import functional as F

from . import checks
from .dataset import HEATMAP_SIGMA, PickPlaceDataset, StoredDataset, load_dataset
from .dataset.loader import sample_coverage
from .io import write_text_atomic
from .models import CheckpointError, ModelConfig, build_model, read_checkpoint, save_checkpoint
from .policy import ExhaustiveSearch, Policy, make_policy


PRECISIONS = ("float32", "bfloat16")
#: Validation figures a run can select its best checkpoint on (`TrainConfig.select_on`).
SELECTIONS = ("val_error", "val_place_given_pick")
#: how the learning rate moves over a run (`TrainConfig.lr_schedule`)
LR_SCHEDULES = ("constant", "cosine")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that determines a training run (saved with its checkpoints)."""

    model: ModelConfig = field(default_factory=ModelConfig)
    steps: int = 2000
    batch_size: int = 16
    lr: float = 1e-4
    negative_ratio: float = 0.5
    #: share of the negatives drawn from the band along the cloth's outline (`dataset.edge_band`), where
    #: every demonstrated pick lies; the rest anywhere on the cloth (the paper's)
    edge_negatives: float = 0.0
    #: times each sample of a fold (a move over `FOLD_LABEL_PX`, `fold_samples`) appears in a training epoch, against
    #: once for a smoothing pull: ten demonstrations hold 20 folds against about 90 pulls, and the
    #: policy must rank a fold's place map above every pull's on a smooth cloth. The copies are
    #: alike within an epoch (a sample's negative draw is seeded by epoch and index), so they weigh
    #: the folds up without adding variety; augmentation already gives each fold 20 views
    fold_repeats: int = 1
    #: "constant" keeps `lr` throughout (the paper's); "cosine" anneals it from `lr` to 0 over `steps`
    #: (half a cosine), so that the last steps make small moves and the kept checkpoint is not one
    #: noisy step of a constant-rate walk (`lr_at`)
    lr_schedule: str = "constant"
    #: > 0: validate and keep an exponential moving average of the weights (Polyak averaging) with this
    #: decay per step, instead of the weights of the step itself (`averaged_decay`); 0 = off
    average: float = 0.0
    validate_every: int = 500
    validation_stride: int = 2
    validation_samples: int = 32  # validation observations scored (evenly spaced); 0 = all
    log_every: int = 10
    seed: int = 0
    #: "bfloat16" runs the forward pass under bfloat16 autocast (the loss and the weights stay float32):
    #: 1.5x the steps/s on a CPU with AMX (benchmarks/training.py, width 8, batch 16); validation is
    #: float32 either way
    precision: str = "float32"
    #: the validation figure that picks the best checkpoint: "val_error" (the full selection's error)
    #: or "val_place_given_pick" (PickToPlace only: the place error given the demonstrated pick)
    select_on: str = "val_error"

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "validate_every", "validation_stride", "log_every"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        if not 0.0 <= self.average < 1.0:
            raise ValueError(f"average must lie in [0, 1), got {self.average}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {self.precision!r}")
        if not 0.0 <= self.negative_ratio <= 1.0:
            raise ValueError(f"negative_ratio must lie in [0, 1], got {self.negative_ratio}")
        if not 0.0 <= self.edge_negatives <= 1.0:
            raise ValueError(f"edge_negatives must lie in [0, 1], got {self.edge_negatives}")
        if int(self.fold_repeats) != self.fold_repeats or self.fold_repeats < 1:
            raise ValueError(f"fold_repeats must be a whole number >= 1, got {self.fold_repeats}")
        if self.select_on not in SELECTIONS:
            raise ValueError(f"select_on must be one of {SELECTIONS}, got {self.select_on!r}")
        if self.model.architecture == "pickplace" and self.select_on == "val_place_given_pick":
            raise ValueError("the Pick+Place baseline has no pick input, so it cannot be selected on its place "
                             "given the pick: use select_on='val_error'")
        if self.model.architecture == "pickplace" and self.edge_negatives != 0:
            raise ValueError("the Pick+Place baseline has no pick input, so it has no negatives to draw along the "
                             f"outline: edge_negatives must be 0, got {self.edge_negatives}")
        if self.model.architecture == "pickplace" and self.negative_ratio != 0:
            raise ValueError("the Pick+Place baseline has no pick input, so it trains without negatives: "
                             f"negative_ratio must be 0, got {self.negative_ratio}")

    @staticmethod
    def for_model(model: ModelConfig, **options) -> "TrainConfig":
        """A config for `model` with its architecture's default negatives (0.5 PickToPlace, 0 Pick+Place)."""
        options.setdefault("negative_ratio", 0.0 if model.architecture == "pickplace" else 0.5)
        return TrainConfig(model=model, **options)

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(data: dict) -> "TrainConfig":
        data = dict(data)
        data["model"] = ModelConfig.from_dict(data.get("model", {}))
        return TrainConfig(**data)


def lr_at(config: TrainConfig, step: int) -> float:
    """The learning rate of the update that takes a run from `step` to `step` + 1 (a pure function
    of the step, so a resumed run follows the same schedule)."""
    if config.lr_schedule == "cosine":
        return config.lr * 0.5 * (1.0 + math.cos(math.pi * min(step, config.steps) / config.steps))
    return config.lr


def averaged_decay(config: TrainConfig, step: int) -> float:
    """The weight average's decay after update `step` (1-based): `config.average`, but shorter at the
    start ((1 + step) / (10 + step)) so that the average does not remember the initial weights."""
    return min(config.average, (1.0 + step) / (10.0 + step))


def _state_copy(model) -> dict[str, torch.Tensor]:
    """A copy of `model`'s weights and buffers, detached from it."""
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def _average_into(averaged: dict[str, torch.Tensor], model, decay: float) -> None:
    with torch.no_grad():
        for name, value in model.state_dict().items():
            if value.is_floating_point():
                averaged[name].mul_(decay).add_(value, alpha=1.0 - decay)
            else:
                averaged[name].copy_(value)


@contextmanager
def _weights(model, state: dict[str, torch.Tensor] | None) -> Iterator[None]:
    """`model` holds `state` inside the block (None: its own weights), and its own weights after it."""
    if state is None:
        yield
        return
    own = _state_copy(model)
    model.load_state_dict(state)
    try:
        yield
    finally:
        model.load_state_dict(own)


def run_paths(out: str | Path) -> dict[str, Path]:
    """The files a run with best checkpoint `out` writes."""
    out = Path(out)
    stem = out.with_suffix("")
    return {"best": out, "last": Path(f"{stem}.last.pt"), "log": Path(f"{stem}.log.jsonl"),
            "config": Path(f"{stem}.json")}


def check_run_paths(paths: dict[str, Path], data: str | Path | None = None) -> None:
    """Refuse (ValueError) a run whose files would overwrite each other or the dataset: `--out
    model.json` would make the run summary (stem + .json) the best checkpoint itself."""
    from .dataset.build import MANIFEST, SPLITS

    names = {"best": "best checkpoint", "last": "resume state (.last.pt)", "log": "training log (.log.jsonl)",
             "config": "run summary (.json)"}
    inputs = [] if data is None else [Path(data) / MANIFEST, *(Path(data) / f"{s}.npz" for s in SPLITS)]
    checks.distinct_outputs({names[k]: v for k, v in paths.items()}, inputs)
    if paths["best"].suffix != ".pt":
        raise ValueError(f"the checkpoint {paths['best']} should end in .pt (its summary is written beside it as "
                         f"{paths['config'].name})")


def pick_device(device: str | torch.device | None = None) -> torch.device:
    """`device` if given, else CUDA when present, else CPU.

    Refuses (ValueError) a name torch does not know ("banana") and a CUDA device this machine lacks,
    so that a run does not fail at its first step.
    """
    if device is None:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        chosen = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device {device!r} is not a torch device name (cpu, cuda, cuda:0, mps)") from None
    if chosen.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise ValueError(f"device {device!r}: this machine has no CUDA GPU torch can use (use cpu)")
        if chosen.index is not None and chosen.index >= count:
            raise ValueError(f"device {device!r}: this machine has {count} CUDA device(s)")
    elif chosen.type not in ("cpu", "mps"):
        raise ValueError(f"device {device!r}: training runs on cpu or cuda")
    elif chosen.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"device {device!r}: MPS is not available on this machine")
    return chosen


#: A demonstrated action that moves its pick more than this (64x64 pixels) is a fold (`fold_samples`).
#: In the shipped episodes the seeing demonstrator's pulls move 8-19 px and its folds 31-49 px, so the
#: rule marks exactly their last two steps; a correction recording's folds can come anywhere in it.
FOLD_LABEL_PX = 25.0


def fold_samples(stored: StoredDataset, split: str = "train") -> np.ndarray:
    """Per sample of `split`, whether its action is a fold: a move of more than `FOLD_LABEL_PX` from
    the demonstrated pick to the place, measured on the action's unaugmented sample."""
    from .evaluation.diagnostics import original_samples

    arrays = stored[split]
    if len(arrays["action_episode"]) == 0:
        return np.zeros(len(arrays["action"]), dtype=bool)
    originals = original_samples(arrays)
    move = np.linalg.norm(np.asarray(arrays["place"], np.float64)[originals]
                          - np.asarray(arrays["pick"], np.float64)[originals], axis=1)
    return (move > FOLD_LABEL_PX)[np.asarray(arrays["action"], np.int64)]


def epoch_pool(folds: np.ndarray, fold_repeats: int) -> np.ndarray:
    """The sample indices one epoch draws from: every sample once, a fold's `fold_repeats` times."""
    counts = np.where(folds, int(fold_repeats), 1)
    return np.repeat(np.arange(len(folds)), counts)


def _batch_indices(pool: np.ndarray, batch_size: int, seed: int, step: int) -> tuple[int, np.ndarray]:
    """(epoch, sample indices) of training step `step`, from the epoch's `pool` of indices (`epoch_pool`):
    a pure function of (seed, step)."""
    n = len(pool)
    per_epoch = max(1, n // batch_size)
    epoch, k = divmod(step, per_epoch)
    order = np.random.default_rng([seed, epoch, 0x5EED]).permutation(n)
    if n < batch_size:  # a tiny dataset: repeat the permutation to fill one batch
        order = np.resize(order, batch_size)
    return epoch, pool[order[k * batch_size:(k + 1) * batch_size]]


def _collate(dataset: PickPlaceDataset, indices: np.ndarray, device: torch.device) -> dict[str, torch.Tensor]:
    items = [dataset[int(i)] for i in indices]
    return {k: torch.stack([it[k] for it in items]).to(device) for k in ("observation", "pick_map", "target", "coverage")}


def _loss(model, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """BCE with logits: PickToPlace's place map given the pick; Pick+Place's pick and place maps.
    A network with the coverage input is fed each sample's unscaled coverage."""
    coverage = batch["coverage"] if model.config.coverage else None
    if model.config.architecture == "pickplace":
        logits = model(batch["observation"], coverage=coverage)
        return (F.binary_cross_entropy_with_logits(logits[:, :1], batch["pick_map"]) +
                F.binary_cross_entropy_with_logits(logits[:, 1:], batch["target"]))
    return F.binary_cross_entropy_with_logits(model(batch["observation"], batch["pick_map"], coverage),
                                              batch["target"])


def validation_error(policy: Policy, stored: StoredDataset, samples: int = 0) -> dict[str, float]:
    """Mean squared pixel error (64x64 px^2) of the policy's pick and place on validation samples.

    `policy`: any `handfold.policy.Policy` (training validates PickToPlace with
    `ExhaustiveSearch(validation_stride)`, the paper's stride-2 grid).

    `samples` > 0 scores that many evenly spaced validation samples; 0 scores all of them. A
    network with the coverage input reads it off each (augmented) sample, as a policy would;
    `place_given_pick_error` feeds it the unscaled coverage it was trained with.
    """
    val = stored["validation"]
    n = len(val["pick"])
    if n == 0:
        raise ValueError(f"dataset {stored.path} has no validation samples to validate on")
    index = np.arange(n) if samples <= 0 or samples >= n else np.linspace(0, n - 1, samples).round().astype(int)
    pick_se, place_se = [], []
    for i in index:
        d = policy.decide(val["observation"][i].astype(np.float32), val["mask"][i])
        pick_se.append(float(np.sum((d.pick - val["pick"][i]) ** 2)))
        place_se.append(float(np.sum((d.place - val["place"][i]) ** 2)))
    pick_mse, place_mse = float(np.mean(pick_se)), float(np.mean(place_se))
    return {"val_error": pick_mse + place_mse, "val_pick_se": pick_mse, "val_place_se": place_mse,
            "val_samples": int(len(index))}


def place_given_pick_error(model, stored: StoredDataset, batch_size: int = 64) -> dict[str, float]:
    """PickToPlace's place given the demonstrated pick, on every validation sample (augmented copies
    included): the mean squared error (64x64 px^2) of its place map's argmax, and the share within
    `handfold.evaluation.WITHIN_PX` pixels. One forward pass per sample, in batches."""
    from .dataset import gaussian_heatmaps
    from .evaluation.diagnostics import WITHIN_PX

    val = stored["validation"]
    n = len(val["pick"])
    if n == 0:
        raise ValueError(f"dataset {stored.path} has no validation samples to validate on")
    size, sigma = model.config.image_size, model.config.sigma
    device = next(model.parameters()).device
    coverage = sample_coverage(val)
    errors = []
    with torch.inference_mode():
        for start in range(0, n, batch_size):
            part = slice(start, min(n, start + batch_size))
            picks = np.rint(val["pick"][part].astype(np.float64))
            obs = torch.from_numpy(val["observation"][part].astype(np.float32))[:, None]
            maps = torch.from_numpy(gaussian_heatmaps(picks, size, sigma))[:, None]
            cover = torch.from_numpy(coverage[part]).to(device) if model.config.coverage else None
            logits = model(obs.to(device), maps.to(device), cover)[:, 0].flatten(1)
            flat = logits.argmax(dim=1).cpu().numpy()
            found = np.stack([flat % size, flat // size], axis=1).astype(np.float64)
            errors.append(np.sum((found - val["place"][part].astype(np.float64)) ** 2, axis=1))
    se = np.concatenate(errors)
    return {"val_place_given_pick": float(se.mean()), "val_place_within": float(np.mean(se <= WITHIN_PX**2)),
            "val_place_samples": int(n)}


def _saved_config(saved) -> "TrainConfig | None":
    """A checkpoint's training config, compared as a config: a run saved before a field existed
    resumes under that field's default. None if it is not a readable config."""
    try:
        return TrainConfig.from_dict(saved) if isinstance(saved, dict) else None
    except (TypeError, ValueError):
        return None


def _log_record(line: str, where: str) -> dict:
    try:
        record = checks.json_object(json.loads(line), where)
    except json.JSONDecodeError as err:
        raise ValueError(f"{where} is not valid JSON: {err}") from None
    checks.field(record, "step", where, integer=True, minimum=0)
    for key, value in record.items():
        # losses and errors are numbers (NaN included: a diverged run is a fact to plot), "best" a flag
        expected = bool if key == "best" else (int, float)
        if not isinstance(value, expected) or (expected != bool and isinstance(value, bool)):
            raise ValueError(f"{where}: {key} must be {'true or false' if key == 'best' else 'a number'}, "
                             f"got {value!r}")
    return record


def read_training_log(path: str | Path) -> list[dict]:
    """A run's `.log.jsonl` as records ({"step", "loss"} and the validations' figures), each checked:
    a JSON object with an integer step and numbers, or ValueError naming the file and line.
    A torn last line (the run was killed while writing it) is left out with a warning."""
    path = Path(path)
    text = path.read_text()
    lines = text.splitlines()
    records = []
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            records.append(_log_record(line, f"{path} line {k + 1}"))
        except ValueError:
            if k == len(lines) - 1 and not text.endswith("\n"):
                warnings.warn(f"{path}: the last line is incomplete (the run was interrupted); left out",
                              stacklevel=2)
                break
            raise
    return records


def _trim_log(path: Path, step: int) -> None:
    """Keep only log lines up to `step` (what the resumed-from checkpoint had seen)."""
    if not path.exists():
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a torn last line is what resuming repairs
        records = [r for r in read_training_log(path) if r["step"] <= step]
    write_text_atomic(path, "".join(json.dumps(r) + "\n" for r in records))


def train(data: str | Path | StoredDataset, out: str | Path, config: TrainConfig | None = None,
          device: str | torch.device | None = None, resume: bool = True, progress: bool = True,
          stop_after: int | None = None) -> dict:
    """Train PickToPlace (or, by `config.model.architecture`, Pick+Place) on the dataset `data`; best checkpoint to `out` (see the module docstring).

    With `resume` and an existing `out.last.pt` of the same config, training continues from it.
    `stop_after` ends the run early after that many steps in total (simulates an interruption; the
    last checkpoint is written). Returns a summary dict (steps, final loss, `best_val_error`: the
    best value of the `select_on` figure, which chose the kept checkpoint).
    """
    from tqdm import tqdm

    config = config or TrainConfig()
    paths = run_paths(out)
    check_run_paths(paths, data.path if isinstance(data, StoredDataset) else data)  # before any loading
    device = pick_device(device)
    stored = data if isinstance(data, StoredDataset) else load_dataset(data)
    dataset = PickPlaceDataset(stored, split="train", negative_ratio=config.negative_ratio,
                               sigma=config.model.sigma, seed=config.seed, edge_negatives=config.edge_negatives)
    if len(dataset) == 0:
        raise ValueError(f"dataset {stored.path} has no training samples")
    pool = epoch_pool(fold_samples(stored), config.fold_repeats)
    if abs(config.model.sigma - HEATMAP_SIGMA) > 1e-9:
        warnings.warn(f"training with sigma {config.model.sigma}, not HEATMAP_SIGMA {HEATMAP_SIGMA}: the policy "
                      f"will feed the checkpoint's own sigma", stacklevel=2)
    paths["best"].parent.mkdir(parents=True, exist_ok=True)

    model = build_model(config.model, seed=config.seed).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    averaged = _state_copy(model) if config.average > 0 else None
    step, best_error = 0, math.inf
    data_hash = stored.manifest.get("content_sha256")
    if resume and paths["last"].exists():
        state = read_checkpoint(paths["last"], map_location=device)
        if _saved_config(state.get("train_config")) != config or state.get("data_sha256") != data_hash:
            raise CheckpointError(f"{paths['last']} belongs to another run (config or dataset differ); "
                                  f"delete it or pass resume=False")
        model.load_state_dict(state["state_dict"])
        optimizer.load_state_dict(state["optimizer"])
        # batches do not draw from torch's RNG; restored so that anything random in the model would resume too
        torch.set_rng_state(state["torch_rng"])
        if averaged is not None:
            averaged = {k: v.to(device) for k, v in state["averaged"].items()}
        step, best_error = int(state["step"]), float(state["best_error"])
        _trim_log(paths["log"], step)
    elif paths["log"].exists():
        paths["log"].unlink()

    policy = make_policy(model, None if model.config.architecture == "pickplace"
                         else ExhaustiveSearch(config.validation_stride))
    end = config.steps if stop_after is None else min(config.steps, int(stop_after))
    log = paths["log"].open("a")
    extra_common = {"train_config": config.to_dict(), "data_sha256": data_hash}
    loss_value, started = math.nan, time.perf_counter()
    try:
        with tqdm(total=config.steps, initial=step, desc="training", unit="step", file=sys.stderr,
                  disable=not progress) as bar:
            while step < end:
                model.train()
                epoch, indices = _batch_indices(pool, config.batch_size, config.seed, step)
                dataset.set_epoch(epoch)
                batch = _collate(dataset, indices, device)
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.precision == "bfloat16"):
                    loss = _loss(model, batch)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                for group in optimizer.param_groups:
                    group["lr"] = lr_at(config, step)
                optimizer.step()
                step += 1
                if averaged is not None:
                    _average_into(averaged, model, averaged_decay(config, step))
                loss_value = float(loss.detach())
                bar.update(1)
                bar.set_postfix(loss=f"{loss_value:.4f}")
                if step % config.log_every == 0 or step == config.steps:
                    log.write(json.dumps({"step": step, "loss": loss_value}) + "\n")
                if step % config.validate_every == 0 or step == config.steps:
                    model.eval()
                    with _weights(model, averaged):
                        metrics = validation_error(policy, stored, config.validation_samples)
                        if config.model.architecture == "picktoplace":
                            metrics.update(place_given_pick_error(model, stored))
                        improved = metrics[config.select_on] < best_error
                        if improved:
                            best_error = metrics[config.select_on]
                            save_checkpoint(paths["best"], model, {**extra_common, "step": step, **metrics})
                    log.write(json.dumps({"step": step, **metrics, "best": improved}) + "\n")
                log.flush()
                if step % config.validate_every == 0 or step == end:
                    save_checkpoint(paths["last"], model, {
                        **extra_common, "optimizer": optimizer.state_dict(), "torch_rng": torch.get_rng_state(),
                        "step": step, "best_error": best_error,
                        **({} if averaged is None else {"averaged": averaged})})
    finally:
        log.close()
    # best_val_error: the best value of the figure named by select_on (what chose the kept checkpoint)
    summary = {"steps": step, "final_loss": loss_value, "best_val_error": best_error, "select_on": config.select_on,
               "seconds": time.perf_counter() - started, "device": str(device),
               "checkpoint": str(paths["best"]), "data_sha256": data_hash,
               "train_config": config.to_dict()}
    if step >= config.steps:
        write_text_atomic(paths["config"], json.dumps(summary, indent=2) + "\n")
    return summary
