"""How right the tracker was: a tracked episode scored against a synthetic recording's ground truth.

Only synthetic recordings have a truth (`ground_truth.json`, read by `recording.load_ground_truth`);
the tracker never sees it. Tests, `benchmarks/tracking.py` and notebook 01 score with this one
function, so they agree on what "matched" and "off by" mean:

    rows = match_actions(episode, load_ground_truth(folder), camera)

`compare_episodes` applies the same rule between two trackings of one take (a recording and its
copy through another file format, say), the first standing in for the truth.

A true action and a tracked step match when their grasp intervals (pinch closed to pinch opened)
overlap by an intersection-over-union of at least `overlap`, the usual rule for detected actions;
each tracked step matches at most one true action, taken in the order of the true actions, each its
best remaining step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .geometry import PinholeCamera

#: The grasp intervals' IoU above which a tracked step is the true action it overlaps.
MATCH_IOU = 0.5


def _interval_iou(a0: int, a1: int, b0: int, b1: int) -> float:
    union = max(a1, b1) - min(a0, b0)
    return (min(a1, b1) - max(a0, b0)) / union if union > 0 else 0.0


def _table_cm(camera: PinholeCamera, pixel, point: dict) -> float:
    """Centimetres on the table between a tracked pixel (seen at the true point's height) and the true point."""
    xy = camera.pixel_to_table(np.asarray(pixel, dtype=np.float64), point["world"][2])[:2]
    return float(np.linalg.norm(xy - np.asarray(point["world"][:2])) * 100)


def match_actions(episode, truth: dict, camera: PinholeCamera, overlap: float = MATCH_IOU) -> list[dict[str, Any]]:
    """One row per matched pair: `action` and `step` (indices into the truth's actions and the
    episode's steps), `iou`, `grasp_frame_error` and `release_frame_error` (tracked minus true
    frame), `pick_px` (camera pixels), `pick_cm` and `place_cm` (on the table). `camera` is the
    recording's camera (`CameraInfo`, a pinhole camera), `truth` the parsed ground_truth.json."""
    if not 0.0 < overlap <= 1.0:
        raise ValueError(f"overlap must lie in (0, 1], got {overlap}")
    used: set[int] = set()
    rows = []
    for k, action in enumerate(truth["actions"]):
        t0, t1 = action["pinch_close_frame"], action["pinch_open_frame"]
        best, best_iou = None, 0.0
        for j, step in enumerate(episode.steps):
            iou = _interval_iou(t0, t1, step.grasp_frame, step.release_frame)
            if j not in used and iou > best_iou:
                best, best_iou = j, iou
        if best is None or best_iou < overlap:
            continue
        used.add(best)
        step = episode.steps[best]
        rows.append({"action": k, "step": best, "iou": best_iou,
                     "grasp_frame_error": int(step.grasp_frame - t0), "release_frame_error": int(step.release_frame - t1),
                     "pick_px": float(np.linalg.norm(np.asarray(step.pick) - np.asarray(action["pick"]["pixel"]))),
                     "pick_cm": _table_cm(camera, step.pick, action["pick"]),
                     "place_cm": _table_cm(camera, step.place, action["place"])})
    return rows


def episode_as_truth(episode, camera: PinholeCamera) -> dict:
    """A tracked episode in ground_truth.json's form (its steps' grasp intervals, picks and places
    as pixels and table points), so that another tracking of the same take is scored against it by
    `match_actions`."""
    def point(pixel) -> dict:
        return {"pixel": [float(v) for v in pixel],
                "world": camera.pixel_to_table(np.asarray(pixel, dtype=np.float64)).tolist()}

    return {"actions": [{"pinch_close_frame": int(s.grasp_frame), "pinch_open_frame": int(s.release_frame),
                         "pick": point(s.pick), "place": point(s.place)} for s in episode.steps]}


def compare_episodes(reference, other, camera: PinholeCamera,
                     overlap: float = MATCH_IOU) -> list[dict[str, Any]]:
    """`match_actions` of `other` against `reference` (both tracked from the same take, seen by
    `camera`): one row per paired step, `action` indexing the reference's steps and `step` the
    other's, with `place_px` (camera pixels between the two places) added."""
    rows = match_actions(other, episode_as_truth(reference, camera), camera, overlap)
    for row in rows:
        a, b = reference.steps[row["action"]], other.steps[row["step"]]
        row["place_px"] = float(np.linalg.norm(np.subtract(b.place, a.place)))
    return rows
