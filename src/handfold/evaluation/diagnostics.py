"""Where PickToPlace's place prediction holds and where it does not: the place given the pick.

    rows = place_given_pick("data/checkpoints/picktoplace.pt", "outputs/dataset")
    print(format_place_rows(place_rows(rows)))

The closed-loop tables say *that* a policy fails; this says which half of PickToPlace fails, and on
which kind of move. For every demonstrated action of a stored dataset (its original observation,
not an augmented copy) the network is given the demonstrated pick and asked for the place:

- **place error**: pixels from its place map's argmax to the demonstrated place (64x64 pixels,
  0.625 cm each in the course's workspace), and whether it lies within `WITHIN_PX`;
- **score of the demonstrated pick**: that pick's place-map peak (the policy's pick score), and the
  share of the cloth's picks that score higher (0: the policy would choose it; well above 0, with a
  score near 0: the network treats it as it was taught to treat negative picks);
- the predicted move against the demonstrated one (`move_agreement`): its length over the
  demonstrated length and the angle between them, so a place that falls short tells itself apart
  from one that goes astray;
- the demonstrated move's length, and optionally the Pick+Place baseline's place error (its place
  does not depend on the pick);
- **the network's own choice** (the policy's whole decision, as in closed loop but over every
  cloth pixel): how far its pick lies from the demonstrated one, and whether it makes the other
  kind of move: a fold-like move (longer than `FOLD_MOVE_PX`) on a smoothing pull, or a shorter
  one on a fold. The place map given the pick can be right while the choice among picks is not; on
  the training actions this says whether the choice was fitted at all, without a closed loop.

`human_pick_rows` asks the same question in closed loop, of an evaluation of the ``human_pick``
method (the demonstrator picks, the network places): per phase, how far the network's place lies
from the place the demonstrator meant for that pick, on the states the episode reached.

Each action of a dataset is put in a **phase** without ground truth, as a person reads a folding
video: the last two tracked steps of a demonstration are its folds (``fold1``, ``fold2``), the ones
before smooth the cloth (``smooth``); the manifest keeps each episode's number of tracked steps, so
a fold the dataset dropped (a place snapped too far) leaves the others' phases as they were. On the
course's 165 actions this agrees with the synthetic recordings' own labels on 163: episode_000's
second fold was not tracked, so its first fold reads as the second and its last pull as the first
(a fold the tracker misses shifts the phases; one it tracks and the dataset drops does not). Training
actions show what the network fitted, validation actions (held-out demonstrations) what it
generalises to; that split means so only for the dataset the checkpoint was trained on, so a
dataset whose content hash is not the checkpoint's `data_sha256` is warned about.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

#: Phases, in the order of a demonstration.
PHASES = ("smooth", "fold1", "fold2")
#: A place within this many 64x64 pixels (1.9 cm) of the demonstrated one counts as right.
WITHIN_PX = 3.0
#: A move longer than this (64x64 pixels) is fold-like: the course's demonstrated smoothing pulls move
#: 8-19 px, its folds 30-49 px (the shipped dataset's unaugmented actions).
FOLD_MOVE_PX = 20.0


def action_phases(action_step: Sequence[int], episode_steps: Sequence[int]) -> list[str]:
    """The phase of each action from its step and its episode's number of tracked steps: the last
    step is ``fold2``, the one before ``fold1``, earlier ones ``smooth``."""
    if len(action_step) != len(episode_steps):
        raise ValueError(f"need one episode length per action, got {len(action_step)} steps and "
                         f"{len(episode_steps)} lengths")
    phases = []
    for step, steps in zip(action_step, episode_steps):
        if not 0 <= int(step) < int(steps):
            raise ValueError(f"step {step} lies outside an episode of {steps} steps")
        phases.append({1: "fold2", 2: "fold1"}.get(int(steps) - int(step), "smooth"))
    return phases


def original_samples(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """For each action of a split, the index of its unaugmented sample (identity transform)."""
    aug = np.asarray(arrays["augmentation"], dtype=np.float64)
    identity = (aug[:, 0] == 0) & (aug[:, 1] == 0) & (aug[:, 2] == 0) & (aug[:, 3] == 1) & (aug[:, 4] == 1) \
        & (aug[:, 5] == 0)
    out = []
    for action in range(len(arrays["action_episode"])):
        found = np.flatnonzero(identity & (arrays["action"] == action))
        if found.size == 0:
            raise ValueError(f"action {action} has no unaugmented sample in the dataset")
        out.append(int(found[0]))
    return np.array(out, dtype=np.int64)


def place_given_pick(checkpoint: str | Path, dataset: str | Path, splits: Sequence[str] = ("train", "validation"),
                     limit: int | None = None, pickplace: str | Path | None = None,
                     progress: bool = True) -> list[dict]:
    """One row per demonstrated action (see the module docstring): split, sample (its index in the
    split), episode name, step, phase, move_px, place_error_px, within, pick_score, share_above, and
    pickplace_place_error_px with a Pick+Place checkpoint. `limit` keeps the first actions of each
    split (a quick look). Every cloth pixel is scored for `share_above` (the exhaustive search),
    about a second per action on a 2-core CPU (torch). The same search's decision gives the own
    choice's fields: choice_pick_error_px, choice_move_px and choice_other_kind (see the module
    docstring)."""
    import warnings

    from tqdm import tqdm

    from ..dataset import load_dataset, snap_to_mask
    from ..models import load_checkpoint, read_checkpoint
    from ..policy import ExhaustiveSearch, PickPlacePolicy, PickToPlacePolicy

    if limit is not None and int(limit) < 1:
        raise ValueError(f"limit must be >= 1, got {limit}")
    model, _ = load_checkpoint(checkpoint, "picktoplace")
    policy = PickToPlacePolicy(model, ExhaustiveSearch())
    baseline = PickPlacePolicy(load_checkpoint(pickplace, "pickplace")[0]) if pickplace is not None else None
    stored = load_dataset(dataset)
    trained_on, content = read_checkpoint(checkpoint).get("data_sha256"), stored.manifest["content_sha256"]
    if trained_on != content:
        warnings.warn(f"{checkpoint} was trained on the dataset with content hash {trained_on}, {dataset} has "
                      f"{content}: unless it is the same data rebuilt, its training and held-out actions are not "
                      "the checkpoint's", stacklevel=2)
    episodes = stored.manifest["episodes"]
    rows = []
    for split in splits:
        arrays = stored[split]
        samples = original_samples(arrays)
        phases = action_phases(arrays["action_step"], [episodes[int(e)]["steps"] for e in arrays["action_episode"]])
        chosen = range(len(samples)) if limit is None else range(min(int(limit), len(samples)))
        for action in tqdm(chosen, desc=f"place given pick ({split})", disable=not progress):
            i = samples[action]
            depth = arrays["observation"][i].astype(np.float32)
            mask = arrays["mask"][i]
            pick, place = arrays["pick"][i].astype(np.float64), arrays["place"][i].astype(np.float64)
            pixel, _ = snap_to_mask(np.rint(pick), mask, erosion=0)  # stored picks lie on the mask; to be sure
            decision = policy.place_given(depth, pixel, mask)
            own = policy.decide(depth, mask)
            scores = own.pick_scores[mask]
            own_move = float(np.linalg.norm(own.place - own.pick))
            row = {"split": split, "sample": int(i), "episode": episodes[int(arrays["action_episode"][action])]["name"],
                   "step": int(arrays["action_step"][action]), "phase": phases[action],
                   "move_px": float(np.linalg.norm(place - pick)),
                   "place_error_px": float(np.linalg.norm(decision.place - place)),
                   **move_agreement(decision.place - pixel, place - pixel),
                   "pick_score": decision.score, "share_above": float(np.mean(scores > decision.score)),
                   "choice_pick_error_px": float(np.linalg.norm(own.pick - pick)), "choice_move_px": own_move,
                   "choice_other_kind": (own_move > FOLD_MOVE_PX) != (phases[action] != "smooth")}
            row["within"] = row["place_error_px"] <= WITHIN_PX
            if baseline is not None:
                row["pickplace_place_error_px"] = float(np.linalg.norm(baseline.decide(depth, mask).place - place))
            rows.append(row)
    return rows


def move_agreement(predicted: np.ndarray, demonstrated: np.ndarray) -> dict:
    """How a predicted move (place - pick) compares with the demonstrated one: `length_ratio` (its
    length over the demonstrated length) and `direction_error_deg` (the angle between them, 0-180);
    NaN where either move has no length. Tells a place that falls short from one that goes astray."""
    predicted, demonstrated = np.asarray(predicted, np.float64), np.asarray(demonstrated, np.float64)
    a, b = float(np.linalg.norm(predicted)), float(np.linalg.norm(demonstrated))
    if a < 1e-9 or b < 1e-9:
        return {"length_ratio": a / b if b >= 1e-9 else math.nan, "direction_error_deg": math.nan}
    cosine = float(np.clip(np.dot(predicted, demonstrated) / (a * b), -1.0, 1.0))
    return {"length_ratio": a / b, "direction_error_deg": math.degrees(math.acos(cosine))}


def place_rows(rows: Sequence[dict]) -> list[dict]:
    """Per split and phase: actions, median move, median place error, share within `WITHIN_PX`,
    median score of the demonstrated pick and median share of picks scoring above it; where the
    rows have them, the own choice's median pick error and the share of actions it answers with the
    other kind of move, and the baseline's median place error."""
    out = []
    for split in dict.fromkeys(r["split"] for r in rows):
        for phase in PHASES:
            mine = [r for r in rows if r["split"] == split and r["phase"] == phase]
            if not mine:
                continue
            row = {"split": split, "phase": phase, "actions": len(mine),
                   "move_px": float(np.median([r["move_px"] for r in mine])),
                   "place_error_px": float(np.median([r["place_error_px"] for r in mine])),
                   "within": float(np.mean([r["within"] for r in mine])),
                   "pick_score": float(np.median([r["pick_score"] for r in mine])),
                   "share_above": float(np.median([r["share_above"] for r in mine]))}
            if all("length_ratio" in r for r in mine):
                row["length_ratio"] = float(np.nanmedian([r["length_ratio"] for r in mine]))
                row["direction_error_deg"] = float(np.nanmedian([r["direction_error_deg"] for r in mine]))
            if all("choice_other_kind" in r for r in mine):
                row["choice_pick_error_px"] = float(np.median([r["choice_pick_error_px"] for r in mine]))
                row["choice_other_kind"] = float(np.mean([r["choice_other_kind"] for r in mine]))
            if all("pickplace_place_error_px" in r for r in mine):
                row["pickplace_place_error_px"] = float(np.median([r["pickplace_place_error_px"] for r in mine]))
            out.append(row)
    return out


def format_place_rows(rows: Sequence[dict]) -> str:
    """`place_rows` as a markdown table (pixels of the 64x64 observation)."""
    baseline = all("pickplace_place_error_px" in r for r in rows) and bool(rows)
    moves = all("length_ratio" in r for r in rows) and bool(rows)
    choices = all("choice_other_kind" in r for r in rows) and bool(rows)
    head = ["split", "phase", "actions", "move (px)", "place error given the pick (px)",
            f"within {WITHIN_PX:g} px", "score of the demonstrated pick", "share of picks scoring higher"]
    if moves:
        head += ["predicted / demonstrated move length", "direction error (deg)"]
    if choices:
        head += ["own choice: pick error (px)", "own choice: the other kind of move"]
    if baseline:
        head.append("Pick+Place place error (px)")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["split"], r["phase"], str(r["actions"]), f"{r['move_px']:.1f}", f"{r['place_error_px']:.1f}",
                 f"{r['within']:.2f}", f"{r['pick_score']:.3f}", f"{r['share_above']:.2f}"]
        if moves:
            cells += [f"{r['length_ratio']:.2f}", f"{r['direction_error_deg']:.0f}"]
        if choices:
            cells += [f"{r['choice_pick_error_px']:.1f}", f"{r['choice_other_kind']:.2f}"]
        if baseline:
            cells.append(f"{r['pickplace_place_error_px']:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def human_pick_rows(evaluation) -> list[dict]:
    """Per phase of a ``human_pick`` evaluation's actions: how many, the median distance (64x64
    pixels) from the network's place to the place the demonstrator meant, the share within
    `WITHIN_PX`, and the median score of the demonstrator's pick."""
    if evaluation.method != "human_pick":
        raise ValueError(f"needs an evaluation of the human_pick method, got {evaluation.method!r}")
    actions = [s.action for r in evaluation.records for s in r.steps if s.action is not None]
    out = []
    for phase in PHASES:
        mine = [a for a in actions if a.get("phase") == phase]
        if not mine:
            continue
        gap = [float(np.linalg.norm(np.subtract(a["place_px"], a["human_place_px"]))) for a in mine]
        out.append({"phase": phase, "actions": len(mine), "place_gap_px": float(np.median(gap)),
                    "within": float(np.mean([g <= WITHIN_PX for g in gap])),
                    "pick_score": float(np.median([a["score"] for a in mine]))})
    return out


def format_human_pick_rows(rows: Sequence[dict]) -> str:
    """`human_pick_rows` as a markdown table."""
    head = ["phase", "actions", "network place to the demonstrator's (px, median)", f"within {WITHIN_PX:g} px",
            "score of the demonstrator's pick"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += [f"| {r['phase']} | {r['actions']} | {r['place_gap_px']:.1f} | {r['within']:.2f} | {r['pick_score']:.3f} |"
              for r in rows]
    return "\n".join(lines)
