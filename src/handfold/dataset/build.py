"""From tracked episodes to a stored dataset: labels, the split by episode, augmentation, storage.

    build_dataset(["data/episodes/episode_000.json", ...], "outputs/dataset")

writes a folder

    manifest.json    what went in (episode files and their hashes, recordings), the parameters,
                     counts, the actions dropped and why, snap distances, a content hash, and the
                     sha256 and size of each array file
    train.npz        the training samples (and validation.npz the validation ones), no pickle:
        observation  (N, 64, 64) float16  normalised height above the table (1 = HEIGHT_RANGE), 0 off the cloth
        mask         (N, 64, 64) bool     the IR cloth mask
        pick, place  (N, 2) float32       (x, y) = (column, row) in 64x64 pixels, pixel centres at integers
        action       (N,) int32           which action (row of the action_* arrays) the sample augments
        augmentation (N, 7) float64       the transform drawn (TRANSFORM_FIELDS); identity for originals
        action_episode (A,) int32         index into the manifest's "episodes"
        action_step  (A,) int32           index of the step in its episode
        action_frames (A, 2) int32        colour frames of the observations before and after
        action_snap_px (A, 2) float32     how far the pick and the place were snapped (64x64 pixels)

The folder is written under a temporary name and renamed into place when complete, so an
interrupted build never leaves something that looks like a dataset.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import shutil
import tempfile
import zlib
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .. import checks
from ..geometry import OBSERVATION_SIZE, ObservationGeometry
from ..io import file_sha256
from .augment import AugmentConfig, augment_action
from .heatmaps import HEATMAP_SIGMA
from .labels import EROSION_PX, snap_to_mask
from .observation import HEIGHT_RANGE, Observation, ObservationError, observe_recording

FORMAT = "handfold-dataset"
VERSION = 1
MANIFEST = "manifest.json"
SPLITS = ("train", "validation")
#: Arrays every split file holds, in the order the content hash reads them.
ARRAYS = ("observation", "mask", "pick", "place", "action", "augmentation",
          "action_episode", "action_step", "action_frames", "action_snap_px")


class DatasetError(ValueError):
    """A dataset that cannot be built or loaded as asked; the message says what is wrong."""


@dataclass(frozen=True)
class DatasetConfig:
    """Parameters of a dataset build; stored in its manifest.

    `validation`: how many episodes (the last ones by name) form the validation split, 5 of 15 as
    the paper. `max_snap_px`: an action whose pick or place lies further than this (64x64 pixels,
    0.625 cm each) from the eroded cloth mask is dropped, not snapped: tracking went wrong there.
    `min_confidence`: tracked steps below this tracking confidence are dropped.
    `max_place_unseen`: a step whose hand MediaPipe lost for more than this many frames between its
    place reading and the pinch opening (`tracking.Step.place_unseen`) is dropped: the hand moved
    on unseen, so its place is a point of the carry, not where the cloth was laid (4 = the
    tracker's `bridge_gap`, the longest loss it fills in; docs/design.md, section 2).
    `min_move_px`: an action that moves the cloth less than this (pick to place, 64x64 pixels; 3 px
    = 1.9 cm) is dropped: small touch-ups teach the network that the place lies at the pick, and
    since the policy ranks picks by how sharply their place map peaks, a network trained with them
    only nudges the cloth (docs/design.md, section 9; 0 keeps every action).
    """

    validation: int = 5
    max_snap_px: float = 8.0
    erosion: int = EROSION_PX
    min_confidence: float = 0.0
    max_place_unseen: int = 4
    min_move_px: float = 3.0
    seed: int = 0
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self) -> None:
        if not (isinstance(self.validation, int) and self.validation >= 0):
            raise ValueError(f"validation must be a number of episodes >= 0, got {self.validation!r}")
        if not (math.isfinite(self.max_snap_px) and self.max_snap_px >= 0):
            raise ValueError(f"max_snap_px must be >= 0, got {self.max_snap_px}")
        if not (math.isfinite(self.min_move_px) and self.min_move_px >= 0):
            raise ValueError(f"min_move_px must be >= 0, got {self.min_move_px}")
        if self.erosion < 0:
            raise ValueError(f"erosion must be >= 0 pixels, got {self.erosion}")
        if not (isinstance(self.max_place_unseen, int) and self.max_place_unseen >= 0):
            raise ValueError(f"max_place_unseen must be a number of frames >= 0, got {self.max_place_unseen!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["augment"] = self.augment.to_dict()
        return d

    @staticmethod
    def from_dict(data: dict) -> "DatasetConfig":
        d = dict(data)
        d["augment"] = AugmentConfig.from_dict(d.get("augment", {}))
        return DatasetConfig(**d)


@dataclass
class LabelledAction:
    """One usable pick-and-place: the observation before it and its labels in 64x64 pixels."""

    episode: str
    step: int
    observation: Observation
    after: Observation
    pick: np.ndarray  # snapped (x, y)
    place: np.ndarray
    pick_raw: np.ndarray  # where tracking put it, mapped into 64x64 pixels
    place_raw: np.ndarray
    pick_snap_px: float
    place_snap_px: float
    frames: tuple[int, int]  # colour frames of the observations before and after


@dataclass
class EpisodeLabels:
    """What one episode gave: its usable actions and the dropped ones with reasons."""

    name: str
    episode_file: str
    recording: str
    steps: int
    actions: list[LabelledAction]
    dropped: list[dict]
    geometry: ObservationGeometry


def resolve_recording(recording: str, episode_file: Path) -> Path:
    """Find an episode's recording folder: as written, else relative to the episode file's folder
    or any folder above it (an episode in data/episodes/ naming data/recordings/episode_000)."""
    path = Path(recording)
    candidates = [path] if path.is_absolute() else [path] + [p / path for p in Path(episode_file).resolve().parents]
    for c in candidates:
        if c.is_dir():
            return c
    raise DatasetError(f"episode {episode_file} names the recording {recording!r}, which was not found "
                       f"(as written, nor relative to {Path(episode_file).resolve().parent} or its parents)")


def label_episode(episode_file: str | Path, config: DatasetConfig | None = None, recording=None) -> EpisodeLabels:
    """Observations and snapped labels of every step of one tracked episode (no augmentation).

    `recording` may pass the already opened Recording. Steps that cannot be used (no observation,
    low tracking confidence, a place read before the hand was lost, a frame outside the recording,
    an empty or full-frame mask, a depth hole, a short move, a long snap) are listed in `dropped`
    with the reason, never silently skipped.
    """
    from ..recording import RecordingError, open_recording
    from ..tracking import Episode

    config = config or DatasetConfig()
    episode_file = Path(episode_file)
    if not episode_file.is_file():
        raise DatasetError(f"episode file {episode_file} does not exist")
    try:
        episode = Episode.load(episode_file)
    except (ValueError, KeyError, TypeError) as err:
        raise DatasetError(f"{episode_file} is not a readable handfold episode: {err}") from err
    if recording is None:
        path = resolve_recording(episode.recording, episode_file)
        try:
            recording = open_recording(path)
        except RecordingError as err:
            raise DatasetError(f"the recording of {episode_file} cannot be read: {err}") from err
    name = Path(episode.recording).name or episode_file.stem
    geometry = ObservationGeometry.of(recording.camera)
    cache: dict[tuple, Observation | ObservationError] = {}

    def observation(frame, interval) -> tuple[Observation, int]:
        key = (frame, tuple(interval) if interval else None)
        if key not in cache:
            try:
                cache[key] = observe_recording(recording, frame, interval)
            except ObservationError as err:
                cache[key] = err
        if isinstance(cache[key], ObservationError):
            raise cache[key]
        return cache[key]

    actions: list[LabelledAction] = []
    dropped: list[dict] = []
    for i, step in enumerate(episode.steps):
        def drop(reason: str, kind: str) -> None:
            dropped.append({"episode": name, "step": i, "kind": kind, "reason": reason})

        if not step.complete:
            side = "before" if step.observation_before is None else "after"
            drop(f"no still, hand-free observation {side} the action (the hand never left the view, or the "
                 "scene changed with no hand in view after the last one)", "no_observation")
            continue
        if step.confidence < config.min_confidence:
            drop(f"tracking confidence {step.confidence:.2f} below min_confidence {config.min_confidence}",
                 "low_confidence")
            continue
        if step.place_unseen > config.max_place_unseen:
            drop(f"the hand was out of sight for {step.place_unseen} frames before it let go (more than "
                 f"max_place_unseen {config.max_place_unseen}): the place read is not where the cloth was laid",
                 "place_unseen")
            continue
        if not (np.all(np.isfinite(step.pick)) and np.all(np.isfinite(step.place))):
            drop(f"pick {step.pick} or place {step.place} is not finite", "not_finite")
            continue
        try:
            before, f0 = observation(step.observation_before, step.before_interval)
            after, f1 = observation(step.observation_after, step.after_interval)
        except ObservationError as err:
            drop(str(err), "bad_observation")
            continue
        pick_raw = geometry.to_observation(step.pick)
        place_raw = geometry.to_observation(step.place)
        move = float(np.linalg.norm(place_raw - pick_raw))
        if move < config.min_move_px:
            drop(f"the action moves {move:.1f} px (64x64), less than min_move_px {config.min_move_px}", "short_move")
            continue
        pick, d_pick = snap_to_mask(pick_raw, before.mask, config.erosion)
        place, d_place = snap_to_mask(place_raw, after.mask, config.erosion)
        if d_pick > config.max_snap_px:
            drop(f"the pick lies {d_pick:.1f} px (64x64) from the cloth before the action, more than "
                 f"max_snap_px {config.max_snap_px}", "long_pick_snap")
            continue
        if d_place > config.max_snap_px:
            drop(f"the place lies {d_place:.1f} px (64x64) from the cloth after the action, more than "
                 f"max_snap_px {config.max_snap_px}", "long_place_snap")
            continue
        actions.append(LabelledAction(name, i, before, after, pick, place, pick_raw.astype(np.float32),
                                      place_raw.astype(np.float32), d_pick, d_place, (f0, f1)))
    return EpisodeLabels(name, str(episode_file), str(getattr(recording, "path", "")), len(episode.steps),
                         actions, dropped, geometry)


def assign_splits(names: Sequence[str], validation: int) -> dict[str, str]:
    """Episode name -> "train" / "validation": the last `validation` names (sorted) validate."""
    ordered = sorted(names)
    if validation >= len(ordered):
        raise DatasetError(f"validation={validation} episodes leaves none of the {len(ordered)} for training; "
                           f"use at most {len(ordered) - 1}")
    cut = len(ordered) - validation
    return {n: ("train" if k < cut else "validation") for k, n in enumerate(ordered)}


def _action_rng(seed: int, episode: str, step: int) -> np.random.Generator:
    """The augmentation stream of one action: the same draws whichever other episodes are built."""
    return np.random.default_rng([seed, zlib.crc32(episode.encode()), step])


def content_hash(splits: dict[str, dict[str, np.ndarray]]) -> str:
    """sha256 over every array's name, dtype, shape and bytes, splits and arrays in a fixed order."""
    h = hashlib.sha256()
    for split in SPLITS:
        for name in ARRAYS:
            a = np.ascontiguousarray(splits[split][name])
            h.update(f"{split}/{name}/{a.dtype.str}/{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def _empty_split(size: int) -> dict[str, np.ndarray]:
    return {"observation": np.zeros((0, size, size), np.float16), "mask": np.zeros((0, size, size), bool),
            "pick": np.zeros((0, 2), np.float32), "place": np.zeros((0, 2), np.float32),
            "action": np.zeros(0, np.int32), "augmentation": np.zeros((0, 7), np.float64),
            "action_episode": np.zeros(0, np.int32), "action_step": np.zeros(0, np.int32),
            "action_frames": np.zeros((0, 2), np.int32), "action_snap_px": np.zeros((0, 2), np.float32)}


def _augment_split(labelled: list[tuple[int, LabelledAction]], config: DatasetConfig, bar) -> tuple[dict, dict]:
    size = OBSERVATION_SIZE
    if not labelled:
        return _empty_split(size), {"redraws": 0, "fallbacks": 0}
    obs, masks, picks, places, action, aug = [], [], [], [], [], []
    redraws = fallbacks = 0
    for a_index, (_, la) in enumerate(labelled):
        rng = _action_rng(config.seed, la.episode, la.step)
        samples, r, f = augment_action(la.observation.depth, la.observation.mask, la.pick, la.place, rng,
                                       config.augment)
        redraws += r
        fallbacks += f
        for s in samples:
            obs.append(s.depth.astype(np.float16))
            masks.append(s.mask)
            picks.append(s.pick)
            places.append(s.place)
            aug.append(s.transform.to_array())
            action.append(a_index)
        bar.update(1)
    arrays = {
        "observation": np.stack(obs), "mask": np.stack(masks),
        "pick": np.stack(picks).astype(np.float32), "place": np.stack(places).astype(np.float32),
        "action": np.asarray(action, np.int32), "augmentation": np.stack(aug).astype(np.float64),
        "action_episode": np.asarray([e for e, _ in labelled], np.int32),
        "action_step": np.asarray([la.step for _, la in labelled], np.int32),
        "action_frames": np.asarray([la.frames for _, la in labelled], np.int32).reshape(-1, 2),
        "action_snap_px": np.asarray([[la.pick_snap_px, la.place_snap_px] for _, la in labelled],
                                     np.float32).reshape(-1, 2),
    }
    return arrays, {"redraws": redraws, "fallbacks": fallbacks}


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    path.write_bytes(buffer.getvalue())


def _median(values: Iterable[float]) -> float | None:
    v = list(values)
    return float(np.median(v)) if v else None


def _is_within(path: Path, folder: Path) -> bool:
    """Whether `path` is `folder` or lies somewhere inside it (links and `..` resolved)."""
    path, folder = path.resolve(), folder.resolve()
    return path == folder or folder in path.parents


def _check_replaceable(out: Path) -> None:
    """Refuse to replace `out` unless it is a dataset folder this module wrote: a manifest of this
    format and nothing but the files a dataset holds (a folder of someone's notes that happens to
    hold a manifest.json is not one)."""
    if not out.is_dir():
        raise DatasetError(f"{out} exists and is a file, not a dataset folder; refusing to replace it")
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return
    try:
        manifest = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        manifest = None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise DatasetError(f"{out} exists and is not a handfold dataset (no {MANIFEST} of format {FORMAT!r}); "
                           "refusing to replace it")
    # hidden entries (.DS_Store, .ipynb_checkpoints, an interrupted build's leftovers) are not someone's work
    foreign = [name for name in entries
               if name not in {MANIFEST, *(f"{s}.npz" for s in SPLITS)} and not name.startswith(".")]
    if foreign:
        raise DatasetError(f"{out} holds files a dataset does not ({foreign[:5]}); refusing to replace it: "
                           "move them, or choose another --out")


def build_dataset(episodes: Sequence[str | Path], out: str | Path, config: DatasetConfig | None = None,
                  split: dict[str, str] | None = None, overwrite: bool = False, progress: bool = False) -> dict:
    """Label, split, augment and store tracked episodes; returns the manifest written to `out`.

    `episodes`: episode JSON files (from `handfold track`). `split` overrides the split (episode
    name -> "train" / "validation"; default `assign_splits` with `config.validation`). Raises
    DatasetError when an episode or its recording cannot be read, when no training action is
    left, or when `out` exists (unless `overwrite`, and only over a folder that is a dataset).
    """
    from tqdm import tqdm

    config = config or DatasetConfig()
    out = Path(out)
    if not episodes:
        raise DatasetError("no episodes given: pass episode JSON files made by `handfold track`")
    inside = [str(p) for p in episodes if _is_within(Path(p), out)]
    if inside:
        raise DatasetError(f"the episodes {inside} lie inside the output folder {out}; writing the dataset there "
                           "would delete them: choose another --out")
    if out.exists():
        if not overwrite:
            raise DatasetError(f"{out} already exists; pass overwrite=True (--overwrite) to replace it")
        _check_replaceable(out)
    out.parent.mkdir(parents=True, exist_ok=True)

    labels: list[EpisodeLabels] = []
    for path in tqdm(list(episodes), desc="labelling episodes", unit="episode", disable=not progress):
        labels.append(label_episode(path, config))
    names = [e.name for e in labels]
    if len(set(names)) != len(names):
        clashes = {n: [e.recording for e in labels if e.name == n] for n, count in sorted(Counter(names).items())
                   if count > 1}
        shown = "; ".join(f"{n}: {', '.join(paths)}" for n, paths in list(clashes.items())[:3])
        raise DatasetError(f"{len(clashes)} recording name(s) come from more than one recording ({shown}); a dataset "
                           "names an episode by its recording's folder, so rename one of each pair")
    order = sorted(range(len(labels)), key=lambda k: names[k])
    labels = [labels[k] for k in order]
    names = [e.name for e in labels]
    if split is None:
        split = assign_splits(names, config.validation)
    else:
        missing = [n for n in names if split.get(n) not in SPLITS]
        if missing:
            raise DatasetError(f"split gives no 'train' / 'validation' for {missing}")
    inside = sorted({e.recording for e in labels if e.recording and _is_within(Path(e.recording), out)})
    if inside:
        raise DatasetError(f"the recordings {inside} lie inside the output folder {out}; writing the dataset there "
                           "would delete them: choose another --out")
    per_split = {s: [(k, a) for k, e in enumerate(labels) if split[e.name] == s for a in e.actions] for s in SPLITS}
    if not per_split["train"]:
        reasons = "; ".join(f"{d['episode']} step {d['step']}: {d['reason']}" for e in labels for d in e.dropped[:3])
        raise DatasetError("no usable training action is left: " + (reasons or "the episodes have no steps"))
    arrays, stats = {}, {}
    n_actions = sum(len(v) for v in per_split.values())
    with tqdm(total=n_actions, desc=f"augmenting x{config.augment.factor}", unit="action",
              disable=not progress) as bar:
        for s in SPLITS:
            arrays[s], stats[s] = _augment_split(per_split[s], config, bar)

    dropped = [d for e in labels for d in e.dropped]
    snaps = [(a.pick_snap_px, a.place_snap_px) for e in labels for a in e.actions]
    manifest = {
        "format": FORMAT, "version": VERSION,
        "observation_size": OBSERVATION_SIZE, "height_range_m": HEIGHT_RANGE, "heatmap_sigma": HEATMAP_SIGMA,
        "config": config.to_dict(),
        "episodes": [{"name": e.name, "split": split[e.name], "episode_file": e.episode_file,
                      "episode_sha256": file_sha256(Path(e.episode_file)), "recording": e.recording,
                      "workspace_crop": list(e.geometry.crop), "steps": e.steps, "actions": len(e.actions),
                      "dropped": len(e.dropped)} for e in labels],
        "counts": {**{s: {"episodes": sum(split[n] == s for n in names), "actions": len(per_split[s]),
                          "samples": int(len(arrays[s]["pick"]))} for s in SPLITS},
                   "steps": sum(e.steps for e in labels), "dropped_actions": len(dropped)},
        "dropped": dropped,
        "snap_px": {"pick_median": _median(p for p, _ in snaps), "place_median": _median(q for _, q in snaps),
                    "median": _median([v for pair in snaps for v in pair]),
                    "pick_max": max((p for p, _ in snaps), default=None),
                    "place_max": max((q for _, q in snaps), default=None)},
        "augmentation": {s: stats[s] for s in SPLITS},
        "content_sha256": content_hash(arrays),
        "arrays": {"observation": "normalised height above the table, 1 = height_range_m, 0 off the cloth",
                   "pick/place": "(x, y) = (column, row) in observation pixels"},
        "files": {},
    }
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    try:
        for s in SPLITS:
            path = tmp / f"{s}.npz"
            _write_npz(path, arrays[s])
            manifest["files"][f"{s}.npz"] = {"sha256": file_sha256(path), "bytes": path.stat().st_size}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1))
        os.chmod(tmp, 0o755)
        old = None
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


# ------------------------------------------------------------------ loading
@dataclass
class StoredDataset:
    """A dataset folder, checked: the manifest and each split's arrays."""

    path: Path
    manifest: dict
    splits: dict[str, dict[str, np.ndarray]]

    def __getitem__(self, split: str) -> dict[str, np.ndarray]:
        if split not in self.splits:
            raise KeyError(f"no split {split!r}; the splits are {list(self.splits)}")
        return self.splits[split]

    @property
    def config(self) -> DatasetConfig:
        return DatasetConfig.from_dict(self.manifest["config"])


def _check_manifest(manifest, mpath: Path) -> None:
    """The manifest fields `load_dataset` reads, each of the right type (DatasetError naming the field)."""
    try:
        checks.json_object(manifest, str(mpath))
        if manifest.get("format") != FORMAT:
            raise DatasetError(f"{mpath} is not a {FORMAT} manifest")
        if manifest.get("version") != VERSION:
            raise DatasetError(f"{mpath} has version {manifest.get('version')}; this handfold reads version {VERSION}")
        size = checks.field(manifest, "observation_size", str(mpath), integer=True, minimum=1)
        if size != OBSERVATION_SIZE:
            raise DatasetError(f"{mpath}: observation_size {size}; this handfold reads {OBSERVATION_SIZE}")
        for key in ("files", "counts", "config"):
            checks.json_object(manifest.get(key), f"{mpath}: {key}")
        for s in SPLITS:
            entry = checks.json_object(manifest["files"].get(f"{s}.npz", {}), f"{mpath}: files.{s}.npz")
            if entry:
                checks.field(entry, "bytes", f"{mpath}: files.{s}.npz", integer=True, minimum=0)
                if not isinstance(entry.get("sha256"), str):
                    raise checks.FieldError(f"{mpath}: files.{s}.npz.sha256 must be a hex string")
            checks.field(checks.json_object(manifest["counts"].get(s), f"{mpath}: counts.{s}"), "samples",
                  f"{mpath}: counts.{s}", integer=True, minimum=0)
        if not isinstance(manifest.get("content_sha256"), str):
            raise checks.FieldError(f"{mpath}: content_sha256 must be a hex string")
    except checks.FieldError as err:
        raise DatasetError(str(err)) from None


def load_dataset(path: str | Path, verify: bool = True) -> StoredDataset:
    """Load a dataset folder; with `verify`, check every file's size and sha256 against the manifest
    (a truncated or edited file raises DatasetError naming it) and the arrays' shapes."""
    path = Path(path)
    mpath = path / MANIFEST
    if not mpath.is_file():
        raise DatasetError(f"{path} is not a dataset folder: no {MANIFEST} (build one with `handfold build-dataset`)")
    try:
        manifest = json.loads(mpath.read_text())
    except json.JSONDecodeError as err:
        raise DatasetError(f"{mpath} is not valid JSON (truncated?): {err}") from err
    _check_manifest(manifest, mpath)
    splits = {}
    for s in SPLITS:
        name = f"{s}.npz"
        file = path / name
        expected = manifest["files"].get(name)
        if not file.is_file() or expected is None:
            raise DatasetError(f"{file} is missing; rebuild the dataset")
        if verify:
            size = file.stat().st_size
            if size != expected["bytes"]:
                raise DatasetError(f"{file} has {size} bytes but the manifest says {expected['bytes']}: "
                                   "truncated or replaced; rebuild the dataset")
            if file_sha256(file) != expected["sha256"]:
                raise DatasetError(f"{file} does not match the sha256 in the manifest: corrupt or modified")
        try:
            with np.load(file, allow_pickle=False) as data:
                arrays = {k: data[k] for k in ARRAYS}
        except KeyError as err:
            raise DatasetError(f"{file} lacks the array {err}; it needs {list(ARRAYS)}") from err
        except Exception as err:
            raise DatasetError(f"{file} cannot be read (truncated or corrupt?): {err}") from err
        n = len(arrays["pick"])
        size = manifest["observation_size"]
        if arrays["observation"].shape != (n, size, size) or arrays["mask"].shape != (n, size, size):
            raise DatasetError(f"{file}: observation/mask shapes {arrays['observation'].shape} "
                               f"{arrays['mask'].shape} disagree with {n} samples of {size}x{size}")
        if n != manifest["counts"][s]["samples"]:
            raise DatasetError(f"{file} holds {n} samples, the manifest says {manifest['counts'][s]['samples']}")
        splits[s] = arrays
    if verify and content_hash(splits) != manifest["content_sha256"]:
        raise DatasetError(f"the arrays of {path} do not match the manifest's content hash")
    return StoredDataset(path, manifest, splits)


def load_or_build_dataset(path: str | Path, episodes: str | Sequence[str | Path], config: DatasetConfig | None = None,
                          max_episodes: int | None = None, progress: bool = True) -> StoredDataset:
    """The dataset at `path`, built there first when it holds none: from `episodes` (a glob such
    as "data/episodes/*.json", or a list of files; the first `max_episodes` by name), with `config`.

    What a notebook does that may run without the one before it (notebook 03 or 04 without 02).
    An existing dataset is loaded as it is, whatever `config` says: its manifest records how it
    was built.
    """
    import glob

    path = Path(path)
    if not (path / MANIFEST).is_file():
        files = sorted(glob.glob(episodes)) if isinstance(episodes, str) else sorted(str(p) for p in episodes)
        if not files:
            raise DatasetError(f"no dataset at {path} and no episode files match {episodes!r} to build one from")
        build_dataset(files[:max_episodes], path, config, overwrite=True, progress=progress)
    return load_dataset(path)
