"""Benchmark of the seeing demonstrator: how well it smooths and folds, and how consistently it acts.

    python benchmarks/demonstrator.py [--episodes 50] [--seed 20000] [--workers 2] [--oracle] [--pull gap|normal]

Runs the seeing demonstrator (`handfold.world.SeeingDemonstrator`, which is handed camera frames
only) from `--episodes` crumpled starts with seeds `--seed`, `--seed` + 1, ... The default seeds
(20000 on) are used by no recording, no evaluation and no tuning run of the project. Per episode:
the coverage after every action (the paper's coverage, measured on a noise-free render), whether and
when it first reaches 0.9, the best IoU, the success criterion over up to 15 actions.

**Consistency** asks whether views a camera cannot tell apart get the same action. At every state an
episode passes through, before each action, the demonstrator (a copy, with its memory) decides on
the plain view and on perturbed ones; the action counts as kept when its pick and its place each
move at most 2 pixels of the 64x64 observation (1.25 cm). Perturbations:
- `settle`: every particle moved by 1 mm (Gaussian) and the cloth settled again;
- `sensor`: the camera's depth and IR noise;
- `over_under` (on constructed flat states, `--pairs` of them): a corner folded over the cloth
  against the same corner tucked under it, which look alike from above.

`--pull` chooses the seeing demonstrator's smoothing pull (`SeeingSettings.pull`: "normal", the
default, or "gap").

With `--oracle` the privileged planner (`ScriptedDemonstrator`, which reads the particles and looks
ahead on copies of the simulation) runs from the same starts for comparison (about 20 s an episode).

Progress goes to stderr; the last line of stdout is one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import copy
import functools
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

#: Coverage that counts as smoothed, and within how many actions (the gate's definition).
SMOOTH_AT, SMOOTH_WITHIN = 0.9, 10
#: Largest move (64x64 observation pixels) of a pick or place that still counts as the same action.
SAME_PX = 2.0


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _observation_px(world, xy: np.ndarray) -> np.ndarray:
    from handfold.geometry import ObservationGeometry

    geometry = ObservationGeometry.of(world.camera)
    return geometry.to_observation(world.camera.table_to_pixel(np.asarray(xy, dtype=float)))


def _same(world, a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.linalg.norm(_observation_px(world, a.pick) - _observation_px(world, b.pick)) <= SAME_PX
                and np.linalg.norm(_observation_px(world, a.place) - _observation_px(world, b.place)) <= SAME_PX)


def _settle_noise(world, state, rng: np.random.Generator):
    trial = state.copy()
    trial.positions += rng.normal(0.0, 0.001, trial.positions.shape)
    trial.positions[:, 2] = np.maximum(trial.positions[:, 2], world.sim.radius)
    trial.velocities[:] = 0.0
    world.sim.settle(trial)
    world.keep_on_table(trial)
    return trial


def episode(seed: int, oracle: bool = False, consistency: bool = True, pull: str = "normal") -> dict:
    from handfold.world import ClothWorld, ScriptedDemonstrator, SeeingDemonstrator, View, crumpled, episode_success

    world = ClothWorld(seed=seed)
    world.set_state(crumpled(world, seed))
    rng = np.random.default_rng([seed, 5])
    if oracle:
        demo = ScriptedDemonstrator(world, seed=seed)
    else:
        demo = SeeingDemonstrator.for_world(world, seed=seed, pull=pull)
    history = [world.measure()]
    checks = {"settle": [], "sensor": []}
    start = time.perf_counter()
    while True:
        if oracle:
            action = demo.step()
        else:
            plain = View.of(world.render(noise=False))
            if consistency and not demo.done():
                base = copy.deepcopy(demo).decide(plain)
                state = world.state
                world.set_state(_settle_noise(world, state, rng))
                checks["settle"].append(_same(world, base, copy.deepcopy(demo).decide(View.of(world.render(noise=False)))))
                world.set_state(state)
                noisy = View.of(world.camera.render(state.positions, world.faces, rng, surface_offset=world.sim.radius))
                checks["sensor"].append(_same(world, base, copy.deepcopy(demo).decide(noisy)))
            action = demo.decide(plain)
            if action is not None:
                world.pick_and_place(action.pick, action.place, action.grasp_width)
                demo.advance(action)
        if action is None:
            break
        history.append(world.measure())
    wall = time.perf_counter() - start
    best, success = episode_success(history)
    coverage = [m.coverage for m in history]
    smoothed = next((k for k, c in enumerate(coverage) if c >= SMOOTH_AT), None)
    return {"seed": seed, "actions": len(history) - 1, "success": success, "iou": history[best].iou,
            "isc": max(coverage), "smooth_actions": smoothed, "coverage": coverage, "checks": checks,
            "wall_s": wall}


def over_under_pair(seed: int, pull: str = "normal") -> bool:
    """Whether the demonstrator acts alike on a corner folded over the cloth and the same corner
    tucked under it (`handfold.world.corner_flap`)."""
    from handfold.world import ClothWorld, SeeingDemonstrator, View, corner_flap

    world = ClothWorld(seed=seed)
    actions = []
    for over in (True, False):
        world.set_state(corner_flap(world, seed, over))
        demo = SeeingDemonstrator.for_world(world, seed=seed, pull=pull)
        actions.append(demo.decide(View.of(world.render(noise=False))))
    return _same(world, actions[0], actions[1])


def summarise(episodes: list[dict], prefix: str = "") -> dict:
    smoothed = [e["smooth_actions"] for e in episodes]
    within = [s is not None and s <= SMOOTH_WITHIN for s in smoothed]
    reached = [s for s in smoothed if s is not None]
    return {
        f"{prefix}episodes": len(episodes),
        f"{prefix}smooth_rate": float(np.mean(within)),
        f"{prefix}smooth_actions_median": float(np.median(reached)) if reached else None,
        f"{prefix}full_success_rate": float(np.mean([e["success"] for e in episodes])),
        f"{prefix}isc_mean": float(np.mean([e["isc"] for e in episodes])),
        f"{prefix}iou_mean": float(np.mean([e["iou"] for e in episodes])),
        f"{prefix}actions_mean": float(np.mean([e["actions"] for e in episodes])),
        f"{prefix}episode_wall_s_mean": float(np.mean([e["wall_s"] for e in episodes])),
    }


def _oracle_episode(seed: int) -> dict:
    return episode(seed, oracle=True)


def _run(pool, fn, seeds: list[int]) -> list[dict]:
    """Episodes of `fn` for `seeds` in the pool, each logged as it ends."""
    episodes = []
    for ep in pool.map(fn, seeds):
        episodes.append(ep)
        _log(f"  seed {ep['seed']}: actions {ep['actions']} smoothed at {ep['smooth_actions']} "
             f"isc {ep['isc']:.3f} iou {ep['iou']:.3f} success {ep['success']}")
    return episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=20000, help="seed of the first crumpled start")
    parser.add_argument("--pairs", type=int, default=20, help="over/under look-alike pairs")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--oracle", action="store_true", help="also run the privileged planner from the same starts")
    parser.add_argument("--pull", choices=["gap", "normal"], default="normal",
                        help="the seeing demonstrator's smoothing pull (SeeingSettings.pull)")
    args = parser.parse_args()
    if args.episodes < 1 or args.workers < 1 or args.pairs < 0:
        parser.error("--episodes and --workers must be >= 1, --pairs >= 0")
    seeds = [args.seed + k for k in range(args.episodes)]
    out: dict = {"cores": os.cpu_count()}
    _log(f"seeing demonstrator on {len(seeds)} crumpled seeds from {args.seed} ({args.workers} workers) ...")
    with ProcessPoolExecutor(args.workers) as pool:
        episodes = _run(pool, functools.partial(episode, pull=args.pull), seeds)
        pairs = list(pool.map(functools.partial(over_under_pair, pull=args.pull),
                              [args.seed + 5000 + k for k in range(args.pairs)]))
        out.update(summarise(episodes))
        kept = {name: [c for e in episodes for c in e["checks"][name]] for name in ("settle", "sensor")}
        kept["over_under"] = pairs
        every = [c for cs in kept.values() for c in cs]
        out["consistency"] = float(np.mean(every)) if every else None
        out["consistency_states"] = len(every)
        for name, cs in kept.items():
            out[f"consistency_{name}"] = float(np.mean(cs)) if cs else None
        if args.oracle:
            _log("privileged planner from the same starts ...")
            out.update(summarise(_run(pool, _oracle_episode, seeds), "oracle_"))
    out["parameters"] = vars(args)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
