"""Figures of notebook 04 (matplotlib): the paper's metric plot, a gallery, the baseline's failure.

- `plot_episode_metrics`: coverage (and its running maximum, the ISC) and IoU over a successful and a
  failed episode from the same initial configuration, the step of best IoU marked (the paper's
  "metrics plotted for a successful and failed episode", which ends there);
- `plot_gallery`: the initial and the best-IoU state of each method's best episode per task (the
  paper's "start and best timestep ... for the best episode for each task");
- `plot_correspondence`: the Pick+Place baseline's pick and place maps next to PickToPlace's pick
  scores and the place map of its chosen pick, on one observation (the paper's failure figure);
- `plot_coverage_curves`: every episode's coverage over its actions, one panel per method (how fast,
  and how surely, each one smooths a crumpled cloth before folding);
- `plot_place_given_pick`: PickToPlace's place map for demonstrated picks of held-out
  demonstrations, the demonstrated and the predicted place marked (`diagnostics.place_given_pick`).
- `plot_demonstration_curve`: success and the held-out place against the number of training
  demonstrations (the curve `benchmarks/demonstrations.py` writes).

`success_and_failure`, `best_episode` and `first_fold_examples` choose what to show.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..world import ClothWorld, best_iou
from ..world.metrics import SUCCESS_IOU, fold_polygons
from .methods import METHOD_LABELS
from .protocol import EpisodeRecord, Evaluation


def success_and_failure(records: Sequence[EpisodeRecord], fallback: Sequence[EpisodeRecord] = ()
                        ) -> tuple[EpisodeRecord | None, EpisodeRecord | None]:
    """A successful and a failed episode, from the same initial configuration when there is one with
    both (the paper's figure); each the one with the best IoU of its kind. With no success among
    `records`, the success comes from `fallback` (e.g. Human's episodes), from the failure's
    configuration if it can. None where there is none."""
    by_config: dict[int, list[EpisodeRecord]] = {}
    for r in records:
        by_config.setdefault(r.configuration, []).append(r)
    mixed = [c for c, rs in by_config.items() if any(r.success for r in rs) and not all(r.success for r in rs)]
    pool = by_config[mixed[0]] if mixed else list(records)
    best = lambda rs: max(rs, key=lambda r: r.iou) if rs else None  # noqa: E731
    success, failure = best([r for r in pool if r.success]), best([r for r in pool if not r.success])
    if success is None:
        wins = [r for r in fallback if r.success]
        same = [r for r in wins if failure is not None and r.configuration == failure.configuration]
        success = best(same or wins)
    return success, failure


def best_episode(evaluation: Evaluation) -> EpisodeRecord:
    """The episode with the best IoU (successful ones first)."""
    return max(evaluation.records, key=lambda r: (r.success, r.iou))


def plot_episode_metrics(episodes: Sequence[EpisodeRecord | None], titles: Sequence[str] | None = None):
    """Coverage, ISC (running max of coverage) and IoU per step of each episode, the step of best
    IoU marked (where the paper's plot ends) and the success IoU threshold dotted. One row per
    episode (None rows are left out)."""
    import matplotlib.pyplot as plt

    shown = [(e, t) for e, t in zip(episodes, titles or [None] * len(episodes)) if e is not None]
    if not shown:
        raise ValueError("no episode to plot")
    fig, axes = plt.subplots(len(shown), 1, figsize=(8.5, 2.6 * len(shown)), squeeze=False)
    for ax, (e, title) in zip(axes[:, 0], shown):
        steps = e.steps
        k = [s.step for s in steps]
        coverage = np.array([s.coverage for s in steps])
        ax.plot(k, coverage, "o-", color="tab:blue", label="coverage")
        ax.plot(k, np.maximum.accumulate(coverage), "--", color="tab:blue", alpha=0.5, label="ISC (best so far)")
        ax.plot(k, [s.iou for s in steps], "s-", color="tab:red", label="IoU")
        ax.axhline(SUCCESS_IOU, color="tab:red", ls=":", lw=1, label=f"success IoU {SUCCESS_IOU}")
        ax.axvline(e.best_step, color="gray", lw=6, alpha=0.25, label=f"best IoU (step {e.best_step})")
        ax.set_ylim(0, 1.05)
        ax.set_xlim(-0.3, max(k) + 0.3 if len(k) > 1 else 1)
        ax.set_xlabel("step")
        verdict = "success" if e.success else "failure"
        ax.set_title(title or f"{METHOD_LABELS[e.method]}, {e.task} configuration {e.configuration + 1}, "
                              f"run {e.run}: {verdict} (IoU {e.iou:.3f}, ISC {e.isc:.3f})", fontsize=9)
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    return fig


def plot_gallery(results: Mapping[str, Mapping[str, Evaluation]]):
    """For each method (rows) and task, the initial and best-IoU snapshots of its best episode.
    Needs evaluations run with `keep_images=True`."""
    import matplotlib.pyplot as plt

    tasks = list(results)
    methods = list(dict.fromkeys(m for t in tasks for m in results[t]))
    fig, axes = plt.subplots(len(methods), 2 * len(tasks), figsize=(2.3 * 2 * len(tasks), 2.4 * len(methods)),
                             squeeze=False)
    for i, method in enumerate(methods):
        for j, task in enumerate(tasks):
            for a in axes[i, 2 * j:2 * j + 2]:
                a.axis("off")
            evaluation = results[task].get(method)
            if evaluation is None or not evaluation.records:
                continue
            e = best_episode(evaluation)
            if not e.images:
                raise ValueError(f"{method} on {task} kept no images: evaluate with keep_images=True")
            best = e.steps[e.best_step]
            axes[i, 2 * j].imshow(e.images["initial"])
            axes[i, 2 * j].set_title(f"{METHOD_LABELS[method]} · {task}\nstart: IoU {e.steps[0].iou:.2f}", fontsize=8)
            axes[i, 2 * j + 1].imshow(e.images["best"])
            axes[i, 2 * j + 1].set_title(f"best, step {best.step}: IoU {best.iou:.2f}\n"
                                         f"{'success' if e.success else 'failure'}", fontsize=8)
    fig.tight_layout()
    return fig


def first_fold_iou(world: ClothWorld, pick_xy, place_xy, grasp_width: float) -> float:
    """IoU, after the best alignment, of the cloth after this action with the ideal *first* fold (the
    big triangle: corner onto the opposite corner), simulated on a copy of the world's cloth: how
    good a first fold is, whatever the second does (what it reads for lesser folds: docs/design.md,
    section 9)."""
    cloth = world.config.cloth
    w, l = cloth.width / 2, cloth.length / 2
    square = np.array([[-w, -l], [w, -l], [w, l], [-w, l]])
    half = fold_polygons([square], square[0], square[2])
    state = world.preview(pick_xy, place_xy, grasp_width)
    previous = world.state
    world.state = state
    try:
        mask = world.metric_mask(world.render(noise=False))
    finally:
        world.state = previous
    return best_iou(mask, half, world.metric_pixel_size).iou


def first_fold_examples(world: ClothWorld, states: Sequence, policies: Mapping[str, object]) -> list[dict]:
    """Each policy's action on each (smooth) cloth state and how good a first fold it makes
    (`first_fold_iou`). Returns one dict per state: the observation, and per policy name its
    `PolicyAction` and "fold_iou". The world's own cloth is left as it was."""
    from ..dataset import observe_frame

    previous = world.state
    out = []
    try:
        for state in states:
            world.set_state(state)
            frame = world.render(noise=False)
            example = {"state": state, "observation": observe_frame(frame, world.camera)}
            for name, policy in policies.items():
                action = policy.act(frame, world.camera)
                example[name] = {"action": action, "fold_iou": first_fold_iou(world, action.pick_xy, action.place_xy,
                                                                             action.grasp_width)}
            out.append(example)
    finally:
        world.state = previous
    return out


def _panel(ax, image, mask, title: str, pick=None, place=None, cmap: str = "magma") -> None:
    ax.imshow(np.where(mask, 0.25, 0.0), cmap="gray", vmin=0, vmax=1)
    ax.imshow(np.ma.masked_invalid(image), cmap=cmap, alpha=0.85)
    if pick is not None and place is not None:
        ax.annotate("", xy=place, xytext=pick, arrowprops={"arrowstyle": "->", "color": "cyan", "lw": 1.5})
    if pick is not None:
        ax.plot(*pick, "c^", ms=7)
    if place is not None:
        ax.plot(*place, "co", ms=7, mfc="none", mew=2)
    ax.set_title(title, fontsize=8)
    ax.axis("off")


def plot_correspondence(observation, baseline_decision, ours_decision, baseline_fold_iou: float | None = None,
                        ours_fold_iou: float | None = None):
    """Top: the Pick+Place baseline's pick map and place map (chosen independently) and its action.
    Bottom: PickToPlace's score of each pick it tried, the place map of the pick it chose, its action."""
    import matplotlib.pyplot as plt

    mask, depth = observation.mask, observation.depth
    fig, ax = plt.subplots(2, 3, figsize=(9, 6.2))
    suffix = lambda v: "" if v is None else f" · first-fold IoU {v:.2f}"  # noqa: E731
    b, o = baseline_decision, ours_decision
    _panel(ax[0, 0], b.pick_scores, mask, "Pick+Place: pick map", pick=b.pick)
    _panel(ax[0, 1], b.place_map, mask, "Pick+Place: place map", place=b.place)
    _panel(ax[0, 2], depth, mask, "Pick+Place action" + suffix(baseline_fold_iou), b.pick, b.place, cmap="viridis")
    _panel(ax[1, 0], o.pick_scores, mask, "PickToPlace: score of each pick it tried", pick=o.pick)
    _panel(ax[1, 1], o.place_map, mask, "PickToPlace: place map of its pick", o.pick, o.place)
    _panel(ax[1, 2], depth, mask, "PickToPlace action" + suffix(ours_fold_iou), o.pick, o.place, cmap="viridis")
    fig.tight_layout()
    return fig


def plot_coverage_curves(evaluations: Mapping[str, Evaluation], coverage: float = 0.9):
    """Coverage after each action of every episode, one panel per method, `coverage` dashed (the
    level `tables.smoothing_rows` counts to). A method that smooths climbs fast and stays up until
    its folds halve the coverage; one that does not wanders below the line."""
    import matplotlib.pyplot as plt

    shown = {m: e for m, e in evaluations.items() if e.records}
    if not shown:
        raise ValueError("no evaluation with episodes to plot")
    fig, axes = plt.subplots(1, len(shown), figsize=(3.2 * len(shown), 2.8), sharey=True, squeeze=False)
    for ax, (method, e) in zip(axes[0], shown.items()):
        for r in e.records:
            ax.plot([s.coverage for s in r.steps], color="tab:green" if r.success else "tab:red", alpha=0.5, lw=1)
        ax.axhline(coverage, color="k", ls="--", lw=0.8)
        ax.set_title(METHOD_LABELS.get(method, method))
        ax.set_xlabel("action")
    axes[0, 0].set_ylabel("coverage")
    fig.suptitle("coverage over each episode (green: success, red: failure)", fontsize=10)
    fig.tight_layout()
    return fig


def plot_place_given_pick(checkpoint, dataset, rows: Sequence[dict], split: str = "validation"):
    """For each phase, the action of `split` whose place error is the phase's median (rows of
    `diagnostics.place_given_pick`): the observation, and the network's place map for the
    demonstrated pick (cyan triangle), the demonstrated place (green circle) and the predicted one
    (red cross)."""
    import matplotlib.pyplot as plt

    from ..dataset import load_dataset, snap_to_mask
    from ..models import load_checkpoint
    from ..policy import ExhaustiveSearch, PickToPlacePolicy
    from .diagnostics import PHASES

    chosen = []
    for phase in PHASES:
        mine = sorted((r for r in rows if r["split"] == split and r["phase"] == phase),
                      key=lambda r: r["place_error_px"])
        if mine:
            chosen.append(mine[(len(mine) - 1) // 2])
    if not chosen:
        raise ValueError(f"no rows of split {split!r} to show")
    arrays = load_dataset(dataset)[split]
    policy = PickToPlacePolicy(load_checkpoint(checkpoint, "picktoplace")[0], ExhaustiveSearch())
    fig, ax = plt.subplots(2, len(chosen), figsize=(3.2 * len(chosen), 6.4), squeeze=False)
    for col, r in enumerate(chosen):
        i = r["sample"]
        depth, mask = arrays["observation"][i].astype(np.float32), arrays["mask"][i]
        pick, place = arrays["pick"][i], arrays["place"][i]
        decision = policy.place_given(depth, snap_to_mask(np.rint(pick), mask, erosion=0)[0], mask)  # as the rows
        _panel(ax[0, col], depth, mask, f"{r['episode']} step {r['step']} ({r['phase']})", pick, place, cmap="viridis")
        _panel(ax[1, col], decision.place_map, mask,
               f"place map given the pick · error {r['place_error_px']:.1f} px", pick=decision.pick)
        ax[1, col].plot(*place, "o", color="lime", ms=9, mfc="none", mew=2)
        ax[1, col].plot(*decision.place, "rx", ms=9, mew=2)
    fig.suptitle(f"{split}: the demonstrated pick and place (top), the network's place for that pick (bottom)",
                 fontsize=10)
    fig.tight_layout()
    return fig


def plot_demonstration_curve(curve: Mapping):
    """PickToPlace against the number of training demonstrations (the JSON `benchmarks/demonstrations.py`
    writes): left, closed-loop success on each task it ran, with 95% Wilson intervals; right, the
    share of held-out demonstrated actions whose place given the demonstrated pick lies within 3 px,
    per phase. Every point is trained with the same recipe and scored on the same validation split."""
    import matplotlib.pyplot as plt

    from .tables import wilson_interval

    points = sorted(curve["points"], key=lambda p: p["demonstrations"])
    if not points:
        raise ValueError("the curve has no points to plot")
    counts = [p["demonstrations"] for p in points]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    for task, colour in (("smooth", "tab:blue"), ("heldout", "tab:orange")):
        mine = [p[task] for p in points if task in p]
        if len(mine) != len(points):
            continue
        rate = np.array([m["successes"] / m["episodes"] for m in mine])
        lo, hi = np.array([wilson_interval(m["successes"], m["episodes"]) for m in mine]).T
        ax[0].errorbar(counts, rate, yerr=[rate - lo, hi - rate], marker="o", capsize=3, color=colour,
                       label=f"{task} ({mine[0]['episodes']} starts)")
    ax[0].set_ylim(-0.02, 1.02)
    ax[0].set_ylabel("success rate")
    ax[0].legend(fontsize=8)
    for phase, colour in (("smooth", "tab:blue"), ("fold1", "tab:purple"), ("fold2", "tab:red")):
        ax[1].plot(counts, [p["place_within_3px"].get(phase, np.nan) for p in points], marker="o",
                   color=colour, label=phase)
    ax[1].set_ylim(-0.02, 1.02)
    ax[1].set_ylabel("held-out place within 3 px")
    ax[1].legend(fontsize=8)
    for a in ax:
        a.set_xscale("log", base=2)
        a.set_xticks(counts, [str(c) for c in counts])
        a.set_xlabel("training demonstrations")
    fig.suptitle("PickToPlace against the number of demonstrations", fontsize=10)
    fig.tight_layout()
    return fig
