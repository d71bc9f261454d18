"""Benchmark of the PickToPlace policy: seconds per decision over every pick on the cloth.

    python benchmarks/policy_latency.py [--checkpoint data/checkpoints/picktoplace.pt] [--repeats 5]
                                        [--batch-size 32] [--threads N] [--device cpu]

Observes the flat cloth of the cloth world (~1,300 mask pixels of 64x64) and a crumpled one, and
times `Policy.decide` (batched, channels_last, inference_mode) against `naive_decide` (one pick at a
time) on the flat cloth. Agreement = fraction of the observations where both choose the same pick
and place. Without the checkpoint, a randomly initialised network of the shipped size is timed.
`--threads` sets torch's thread count (1 is far faster when another process shares the cores).
Progress goes to stderr; the last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", default=str(ROOT / "data" / "checkpoints" / "picktoplace.pt"))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--naive-repeats", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's own choice)")
    parser.add_argument("--device", help="cpu or cuda (default: cuda when present)")
    args = parser.parse_args()

    import numpy as np
    import torch

    from handfold.dataset import observe_frame
    from handfold.models import ModelConfig, build_model, count_parameters, load_checkpoint
    from handfold.policy import Policy, naive_decide
    from handfold.training import pick_device
    from handfold.world import ClothWorld, crumpled

    if args.threads:
        torch.set_num_threads(args.threads)
    device = pick_device(args.device)
    if Path(args.checkpoint).is_file():
        model, _ = load_checkpoint(args.checkpoint, architecture="picktoplace")
        source = args.checkpoint
    else:
        model, source = build_model(ModelConfig(width=4, depth=3), seed=0), "random init (no checkpoint)"
    model = model.to(device).eval()
    world = ClothWorld(seed=0)
    flat = observe_frame(world.render(noise=False), world.camera)
    world.set_state(crumpled(world, 1))
    observations = [flat, observe_frame(world.render(noise=False), world.camera)]
    policy = Policy(model, batch_size=args.batch_size)

    def timed(fn, repeats):
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            result = fn()
            if device.type == "cuda":
                torch.cuda.synchronize()
            times.append(time.perf_counter() - start)
        return statistics.median(times), result

    policy.decide(flat)  # warm-up
    decision_s, _ = timed(lambda: policy.decide(flat), args.repeats)
    _log(f"policy: {decision_s:.3f} s per decision on {int(flat.mask.sum())} mask pixels")
    agree = []
    naive_s = None
    for k, obs in enumerate(observations):
        fast = policy.decide(obs)
        seconds, naive = timed(lambda: naive_decide(model, obs), args.naive_repeats if k == 0 else 1)
        naive_s = seconds if k == 0 else naive_s
        agree.append(bool(np.array_equal(fast.pick, naive.pick) and np.array_equal(fast.place, naive.place)))
        _log(f"observation {k}: naive {seconds:.2f} s, same pick and place: {agree[-1]}")
    print(json.dumps({
        "mask_pixels": int(flat.mask.sum()), "decision_s_median": decision_s, "naive_s_median": naive_s,
        "speedup": naive_s / decision_s, "agreement": float(np.mean(agree)), "observations": len(agree),
        "batch_size": args.batch_size, "model": model.config.to_dict(), "parameters": count_parameters(model),
        "checkpoint": source, "device": str(device), "torch_threads": torch.get_num_threads(),
        "cores": os.cpu_count(),
    }))


if __name__ == "__main__":
    main()
