"""Benchmark of PickToPlace training throughput: optimizer steps per second at batch 16.

    python benchmarks/training.py [--data DIR] [--steps 60] [--width 4] [--depth 3] [--skips] [--device cpu]

Trains on a built dataset (`--data`, e.g. from `handfold build-dataset`; default: a tiny one built
from two shipped episodes into a temporary folder) for `--steps` steps with validation off (its
cost is the policy's, see policy_latency.py), after `--warmup` untimed steps. Reports steps per
second, samples per second, the model's size, the device and the machine's core count.
Progress goes to stderr; the last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", help="built dataset folder (default: tiny, from two shipped episodes)")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--width", type=int, default=4)
    parser.add_argument("--depth", type=int, default=3)
    parser.add_argument("--skips", action="store_true")
    parser.add_argument("--context", action="store_true", help="the whole-view branch (as the shipped networks)")
    parser.add_argument("--device", help="cpu or cuda (default: cuda when present)")
    parser.add_argument("--precision", default="float32", choices=["float32", "bfloat16"])
    args = parser.parse_args()

    import torch

    from handfold.dataset import AugmentConfig, DatasetConfig, build_dataset, load_dataset
    from handfold.models import ModelConfig, build_model, count_parameters
    from handfold.training import TrainConfig, pick_device, train

    with tempfile.TemporaryDirectory() as work:
        if args.data:
            stored = load_dataset(args.data)
        else:
            episodes = Path(__file__).resolve().parents[1] / "data" / "episodes"
            print("building a tiny dataset from two shipped episodes ...", file=sys.stderr, flush=True)
            config = DatasetConfig(validation=1, augment=replace(AugmentConfig(), factor=2))
            build_dataset([episodes / "episode_000.json", episodes / "episode_001.json"], Path(work) / "ds",
                          config, progress=False)
            stored = load_dataset(Path(work) / "ds")
        model = ModelConfig(width=args.width, depth=args.depth, skips=args.skips, context=args.context)
        total = args.warmup + args.steps
        config = TrainConfig(model=model, steps=total + 1, validate_every=10**9, log_every=10**9,
                             precision=args.precision)
        device = pick_device(args.device)
        out = Path(work) / "bench.pt"
        train(stored, out, config, device=device, progress=False, stop_after=args.warmup)
        if device.type == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        train(stored, out, config, device=device, progress=True, stop_after=total)
        if device.type == "cuda":
            torch.cuda.synchronize()
        seconds = time.perf_counter() - start
    steps_per_s = args.steps / seconds
    print(json.dumps({
        "steps_per_s": steps_per_s, "samples_per_s": steps_per_s * config.batch_size,
        "batch_size": config.batch_size, "steps": args.steps, "seconds": seconds, "precision": config.precision,
        "model": model.to_dict(), "parameters": count_parameters(build_model(model)),
        "train_samples": int(len(stored["train"]["pick"])), "device": str(device),
        "torch_threads": torch.get_num_threads(), "cores": os.cpu_count(),
    }))


if __name__ == "__main__":
    main()
