"""Benchmark of the cloth world: speed, stability, layering, the demonstrator, rendering.

    python benchmarks/cloth_world.py [--random-actions 500] [--expert-episodes 20] [--workers 2]

Progress goes to stderr; the last line of stdout is one JSON object with the figures.
Action timing runs single-threaded in the main process (one core); the demonstrator episodes run
in `--workers` processes.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def random_actions(n: int, seed: int) -> dict:
    from handfold.world import ClothWorld, crumpled
    from handfold.world.physics import STRETCH

    world = ClothWorld(seed=seed)
    rng = np.random.default_rng(seed)
    world.set_state(crumpled(world, seed))
    times, nan_actions, strains = [], 0, []
    for k in range(n):
        if k % 50 == 0 and k:
            # restart from a fresh crumple now and then, so states stay varied
            world.set_state(crumpled(world, seed + k))
            _log(f"random actions: {k}/{n}")
        pick = world.state.positions[rng.integers(len(world.state.positions)), :2]
        place = rng.uniform(-0.16, 0.16, 2)
        width = float(rng.choice([0.007, 0.03]))
        start = time.perf_counter()
        try:
            world.pick_and_place(pick, place, width)
        except Exception:  # noqa: BLE001 - any failure counts as a NaN action here
            nan_actions += 1
            continue
        times.append(time.perf_counter() - start)
        if not np.all(np.isfinite(world.state.positions)):
            nan_actions += 1
        strains.append(world.sim.edge_strain(world.state, STRETCH))
    return {
        "random_actions": n,
        "nan_actions": nan_actions,
        "action_wall_s_median": float(np.median(times)),
        "action_wall_s_p90": float(np.percentile(times, 90)),
        "edge_strain_p99": float(np.percentile(np.concatenate(strains), 99)),
    }


def fold_thickness_ratio() -> float:
    from handfold.world import WIDE_GRASP, ClothWorld

    world = ClothWorld(seed=0)
    world.set_state(world.sim.flat_state())
    r = world.sim.radius
    flat = np.median(world.state.positions[:, 2]) + r
    a, _, c, _ = world.topology.corners()
    pos = world.state.positions
    world.pick_and_place(pos[a, :2], pos[c, :2], WIDE_GRASP)
    ij = world.topology.grid_ij
    n = world.topology.grid_shape[0] - 1
    folded_half = (ij[:, 0] + ij[:, 1]) < n - 2  # the moved half, away from the crease
    return float((np.median(world.state.positions[folded_half, 2]) + r) / flat)


def expert_episode(seed: int) -> dict:
    from handfold.world import ClothWorld, ScriptedDemonstrator, crumpled, episode_success

    world = ClothWorld(seed=seed)
    world.set_state(crumpled(world, seed))
    demo = ScriptedDemonstrator(world, seed=seed)
    history = [world.measure()]
    start = time.perf_counter()
    while demo.step() is not None:
        history.append(world.measure())
    best, success = episode_success(history)
    return {
        "seed": seed,
        "actions": demo.actions_taken,
        "iou": history[best].iou,
        "isc": max(m.coverage for m in history),
        "initial_coverage": history[0].coverage,
        "success": success,
        "wall_s": time.perf_counter() - start,
    }


def render_ms(repeats: int = 20) -> dict:
    from handfold.world import ClothWorld, crumpled

    world = ClothWorld(seed=0)
    world.set_state(crumpled(world, 0))
    world.render()
    start = time.perf_counter()
    for _ in range(repeats):
        frame = world.render()
    full = (time.perf_counter() - start) / repeats * 1e3
    start = time.perf_counter()
    for _ in range(repeats):
        world.measure(frame)
    measure = (time.perf_counter() - start) / repeats * 1e3
    return {"render_ms": full / 3, "render_frame_ms": full, "measure_ms": measure,
            "render_size": list(world.camera.image_size)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--random-actions", type=int, default=500)
    parser.add_argument("--expert-episodes", type=int, default=20)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--seed", type=int, default=100)
    args = parser.parse_args()

    out: dict = {"cores": os.cpu_count()}
    _log("timing random actions (one core) ...")
    out.update(random_actions(args.random_actions, args.seed))
    _log("fold thickness ...")
    out["fold_thickness_ratio"] = fold_thickness_ratio()
    _log("rendering ...")
    out.update(render_ms())
    _log(f"demonstrator on {args.expert_episodes} crumpled seeds ({args.workers} workers) ...")
    seeds = [args.seed + 1000 + k for k in range(args.expert_episodes)]
    with ProcessPoolExecutor(args.workers) as pool:
        episodes = []
        for ep in pool.map(expert_episode, seeds):
            episodes.append(ep)
            _log(f"  seed {ep['seed']}: actions {ep['actions']} isc {ep['isc']:.3f} iou {ep['iou']:.3f} "
                 f"success {ep['success']}")
    out.update(
        expert_episodes=len(episodes),
        expert_success_rate=float(np.mean([e["success"] for e in episodes])),
        expert_iou_mean=float(np.mean([e["iou"] for e in episodes])),
        expert_isc_mean=float(np.mean([e["isc"] for e in episodes])),
        expert_actions_mean=float(np.mean([e["actions"] for e in episodes])),
        crumpled_coverage_mean=float(np.mean([e["initial_coverage"] for e in episodes])),
        expert_episode_wall_s_mean=float(np.mean([e["wall_s"] for e in episodes])),
        parameters=vars(args),
    )
    print(json.dumps(out))


if __name__ == "__main__":
    main()
