"""Benchmark of the dataset build: how long it takes, what it keeps, and how fast it loads.

    python benchmarks/dataset.py [--episodes "data/episodes/*.json"] [--augment 20] [--validation 5]
                                 [--batches 200] [--workers 0]

Builds the dataset from the tracked episodes (default: the shipped ones) into a temporary folder,
then reads `--batches` batches of 16 through `PickPlaceDataset` and a DataLoader (heatmaps and
negatives made on the fly). Reports episodes, actions kept and dropped (with the reasons' counts),
samples, the build time, samples per second through the loader, the median snap distance (64x64
pixels) and the machine's core count. With no episode files, the recordings under `--recordings`
are tracked first (their tracking time is not part of build_s).
Progress goes to stderr; the last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _episode_files(pattern: str, recordings: str, work: Path) -> list[str]:
    files = sorted(glob.glob(pattern))
    if files:
        return files
    from handfold.tracking import track_recordings

    folders = sorted(p for p in Path(recordings).glob("episode_*") if p.is_dir())
    if not folders:
        raise SystemExit(f"no episode files match {pattern!r} and no recordings are in {recordings}")
    _log(f"no episode files match {pattern!r}: tracking {len(folders)} recordings in {recordings}")
    return [str(f) for f in track_recordings(folders, work / "episodes")]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", default="data/episodes/*.json", help="glob of tracked episode files")
    parser.add_argument("--recordings", default="data/recordings", help="tracked when no episode file matches")
    parser.add_argument("--augment", type=int, default=20)
    parser.add_argument("--validation", type=int, default=5)
    parser.add_argument("--batches", type=int, default=200)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--workers", type=int, default=0)
    args = parser.parse_args()

    import numpy as np
    import torch

    from handfold.dataset import AugmentConfig, DatasetConfig, PickPlaceDataset, build_dataset, load_dataset

    with tempfile.TemporaryDirectory(prefix="handfold-dataset-bench-") as tmp:
        work = Path(tmp)
        files = _episode_files(args.episodes, args.recordings, work)
        config = DatasetConfig(validation=args.validation, augment=AugmentConfig(factor=args.augment))
        _log(f"building from {len(files)} episodes, augmentation x{args.augment}")
        start = time.perf_counter()
        manifest = build_dataset(files, work / "dataset", config, progress=True)
        build_s = time.perf_counter() - start
        start = time.perf_counter()
        load_dataset(work / "dataset")
        load_s = time.perf_counter() - start

        ds = PickPlaceDataset(work / "dataset", "train", negative_ratio=0.5, seed=0)
        loader = torch.utils.data.DataLoader(ds, batch_size=args.batch_size, shuffle=True,
                                             num_workers=args.workers, generator=torch.Generator().manual_seed(0))
        seen = negatives = 0
        start = time.perf_counter()
        while seen < args.batches * args.batch_size:
            for batch in loader:
                seen += len(batch["pick"])
                negatives += int(batch["negative"].sum())
                if seen >= args.batches * args.batch_size:
                    break
        loader_s = time.perf_counter() - start
        bytes_on_disk = sum(p.stat().st_size for p in (work / "dataset").iterdir())

    counts = manifest["counts"]
    reasons = Counter(d["kind"] for d in manifest["dropped"])
    snaps = [v for v in (manifest["snap_px"]["median"],) if v is not None]
    result = {
        "episodes": len(files),
        "steps": counts["steps"],
        "actions": counts["train"]["actions"] + counts["validation"]["actions"],
        "train_actions": counts["train"]["actions"],
        "validation_actions": counts["validation"]["actions"],
        "samples": counts["train"]["samples"] + counts["validation"]["samples"],
        "dropped_actions": counts["dropped_actions"],
        "dropped_reasons": dict(reasons),
        "snap_px_median": round(snaps[0], 3) if snaps else None,
        "snap_px_pick_median": manifest["snap_px"]["pick_median"],
        "snap_px_place_median": manifest["snap_px"]["place_median"],
        "snap_px_max": max(v for v in (manifest["snap_px"]["pick_max"], manifest["snap_px"]["place_max"], 0.0)
                           if v is not None),
        "augmentation_redraws": sum(v["redraws"] for v in manifest["augmentation"].values()),
        "build_s": round(build_s, 2),
        "load_verify_s": round(load_s, 3),
        "loader_samples_per_s": round(seen / loader_s, 1),
        "loader_negative_fraction": round(negatives / max(seen, 1), 3),
        "dataset_bytes": bytes_on_disk,
        "content_sha256": manifest["content_sha256"],
        "parameters": {"augment": args.augment, "validation": args.validation, "batch_size": args.batch_size,
                       "workers": args.workers, "batches": args.batches, "max_snap_px": config.max_snap_px},
        "cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "numpy": np.__version__,
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
