"""Benchmark of the PickToPlace policy: seconds per decision, and agreement with the exact answer.

    python benchmarks/policy_latency.py [--checkpoint data/checkpoints/picktoplace.pt] [--repeats 5]
                                        [--batch-size 32] [--threads N] [--device cpu]
                                        [--dataset DIR] [--agreement-samples 200]
                                        [--search coarse-to-fine|neighbourhood] [--score-window 9]

`--score-window` is the pick score's window (`handfold.policy.pick_score`; 1: the paper's peak).

Timing: the flat cloth of the cloth world (~1,300 mask pixels of 64x64). `decision_s_median` is
`PickToPlacePolicy.decide` with `--search` (by default the policy's default, the coarse-to-fine
search; batched, channels_last, inference_mode);
`exhaustive_s_median` the batched exhaustive search over every mask pixel; `naive_s_median` the
straightforward evaluation, one pick at a time through the whole network (`naive_decide`).
`speedup` = naive / decision.

Agreement: the fraction of validation observations (of `--dataset`, by default a dataset built
from data/episodes into a temporary folder, augmented x5 so that rotated, scaled and mirrored cloths
count too) where the search chooses the same pick and place as its exact version, which scores
every pick (`NeighbourhoodSearch(exhaustive=True)` for the neighbourhood search, `ExhaustiveSearch`
for the coarse-to-fine one);
`exhaustive_naive_agreement` checks the exhaustive search against one-at-a-time evaluation on the
flat and a crumpled cloth. Without the checkpoint, a randomly initialised network is used.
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
    parser.add_argument("--dataset", help="dataset folder whose validation split measures agreement")
    parser.add_argument("--agreement-samples", type=int, default=200)
    parser.add_argument("--search", default="coarse-to-fine", choices=("coarse-to-fine", "neighbourhood"))
    parser.add_argument("--radius", type=int, default=2, help="neighbourhood search: window radius (pixels)")
    parser.add_argument("--screen", default="auto", choices=("auto", "float32", "bfloat16"),
                        help="precision the coarse-to-fine search screens picks in (auto: bfloat16 on "
                             "CPUs with native bfloat16 units; float32 verifies the best either way)")
    parser.add_argument("--verify-top", type=int, default=16, help="coarse-to-fine search")
    parser.add_argument("--refine-top", type=int, help="picks refined around (default 8 neighbourhood, 32 coarse-to-fine)")
    parser.add_argument("--edge-band", type=int, default=2)
    parser.add_argument("--score-window", type=int, help="pick score window (default handfold.policy.SCORE_WINDOW)")
    args = parser.parse_args()

    import numpy as np
    import torch

    from handfold.dataset import observe_frame
    from handfold.models import ModelConfig, build_model, count_parameters, load_checkpoint
    from handfold.policy import (SCORE_WINDOW, CoarseToFineSearch, ExhaustiveSearch, NeighbourhoodSearch,
                                 PickToPlacePolicy, naive_decide)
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
    if args.search == "neighbourhood":
        search = NeighbourhoodSearch(args.radius, refine_top=8 if args.refine_top is None else args.refine_top,
                                     edge_band=args.edge_band)
        exact_search = NeighbourhoodSearch(args.radius, exhaustive=True)
        settings = {"radius": search.radius, "refine_top": search.refine_top, "edge_band": search.edge_band}
    else:
        search = CoarseToFineSearch(refine_top=32 if args.refine_top is None else args.refine_top, screen=args.screen,
                                    verify_top=args.verify_top, edge_band=args.edge_band)
        exact_search = ExhaustiveSearch()
        settings = {"screen": search.precision(device), "verify_top": search.verify_top,
                    "refine_top": search.refine_top, "edge_band": search.edge_band}
    window = SCORE_WINDOW if args.score_window is None else args.score_window
    policy = PickToPlacePolicy(model, search, batch_size=args.batch_size, score_window=window)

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
    decision_s, fast = timed(lambda: policy.decide(flat), args.repeats)
    exhaustive_s, _ = timed(lambda: policy.decide(flat, search=ExhaustiveSearch()), args.repeats)
    _log(f"policy: {decision_s:.3f} s per decision ({search.name}, {int(np.isfinite(fast.pick_scores).sum())} "
         f"picks scored), {exhaustive_s:.3f} s exhaustive, on {int(flat.mask.sum())} mask pixels")
    exact_agree, naive_s = [], None
    for k, obs in enumerate(observations):
        exact = policy.decide(obs, search=ExhaustiveSearch())
        seconds, naive = timed(lambda: naive_decide(model, obs, score_window=window),
                               args.naive_repeats if k == 0 else 1)
        naive_s = seconds if k == 0 else naive_s
        exact_agree.append(bool(np.array_equal(exact.pick, naive.pick) and np.array_equal(exact.place, naive.place)))
        _log(f"observation {k}: naive {seconds:.2f} s, exhaustive gives the same pick and place: {exact_agree[-1]}")

    agree, scored_share = _agreement(policy, exact_search, args.dataset, args.agreement_samples)
    print(json.dumps({
        "mask_pixels": int(flat.mask.sum()), "decision_s_median": decision_s, "search": search.name, **settings,
        "score_window": window,
        "exhaustive_s_median": exhaustive_s, "naive_s_median": naive_s,
        "naive": "one pick at a time through the whole network",
        "speedup": naive_s / decision_s, "agreement": float(np.mean(agree)), "agreement_observations": len(agree),
        "scored_share_mean": float(np.mean(scored_share)),
        "exhaustive_naive_agreement": float(np.mean(exact_agree)),
        "batch_size": args.batch_size, "model": model.config.to_dict(), "parameters": count_parameters(model),
        "checkpoint": source, "device": str(device), "torch_threads": torch.get_num_threads(),
        "cores": os.cpu_count(),
    }))


def _agreement(policy, exact_search, dataset: str | None, samples: int):
    """Per validation observation: the same pick and place as `exact_search`? and the share of mask
    pixels the policy's search scored."""
    import tempfile
    from dataclasses import replace

    import numpy as np

    from handfold.dataset import AugmentConfig, DatasetConfig, build_dataset, load_dataset

    with tempfile.TemporaryDirectory() as tmp:
        if dataset is None:
            dataset = Path(tmp) / "dataset"
            _log("building a validation dataset from data/episodes (augmented x5) ...")
            build_dataset(sorted((ROOT / "data" / "episodes").glob("*.json")), dataset,
                          DatasetConfig(augment=replace(AugmentConfig(), factor=5)), progress=False)
        val = load_dataset(dataset)["validation"]
        n = len(val["pick"])
        index = np.linspace(0, n - 1, min(samples, n)).round().astype(int)
        agree, share = [], []
        for k, i in enumerate(index):
            obs, mask = val["observation"][i].astype(np.float32), val["mask"][i]
            fast = policy.decide(obs, mask)
            exact = policy.decide(obs, mask, search=exact_search)
            agree.append(bool(np.array_equal(fast.pick, exact.pick) and np.array_equal(fast.place, exact.place)))
            share.append(float(np.isfinite(fast.pick_scores).sum() / mask.sum()))
            if (k + 1) % 25 == 0:
                _log(f"agreement {np.mean(agree):.3f} on {k + 1} validation observations")
    return agree, share


if __name__ == "__main__":
    main()
