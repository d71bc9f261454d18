"""Benchmark of the hand tracker against the synthetic ground truth.

    python benchmarks/tracking.py [--recordings data/recordings] [--fresh 5] [--fresh-dir DIR]
    python benchmarks/tracking.py --fit-offset      # also re-fit the pinch offset on the training split

Runs `handfold.tracking` on the shipped recordings and on `--fresh` newly generated ones (unseen
seeds 200.., other skin tones, left hands), matches tracked actions with the true ones (their grasp
intervals overlapping by an IoU >= `--overlap`), and reports how far off the event frames are, event precision / recall, pick and place errors in
centimetres on the table, whether the chosen observation frames are truly still and hand-free, and
end-to-end speed (decoding included). This is a benchmark: it may read ground truth; the tracker does not.

`--fit-offset` fits the pick and place offsets (the tip midpoint's mean displacement along the
hand's axis, in units of hand size; MediaPipe reads a pinched index finger as less curled than it
is) on the training episodes of `--recordings` only; the figures then include those episodes, and
the "validation" and "fresh" groups are the ones the offsets were not fitted on.
Progress goes to stderr; the last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def record_fresh(out: Path, n: int) -> list[Path]:
    from handfold.synthetic import SKIN_TONES, EpisodeSpec, HandStyle, record_episode
    from handfold.synthetic.hand import SLEEVE_COLOURS

    styles = [HandStyle(right=False, skin=SKIN_TONES["light"]),
              HandStyle(right=True, skin=SKIN_TONES["dark"], scale=1.06),
              HandStyle(right=True, skin=SKIN_TONES["brown"], sleeve=None, scale=0.94),
              HandStyle(right=False, skin=SKIN_TONES["tan"], sleeve=SLEEVE_COLOURS[2]),
              HandStyle(right=True, skin=SKIN_TONES["medium"])]
    folders = []
    for k in range(n):
        folder = out / f"episode_{k:03d}"
        if not (folder / "recording.json").exists():
            summary = record_episode(EpisodeSpec(seed=200 + k, style=styles[k % len(styles)]), folder, overwrite=True)
            _log(f"recorded fresh {folder.name}: {summary['frames']} frames, {summary['actions']} actions")
        folders.append(folder)
    return folders


def evaluate(folder: Path, config, overlap: float, track=None) -> dict:
    """Track one recording (or reuse `track`) and compare with its ground truth."""
    from handfold.recording import load_ground_truth, read_metadata
    from handfold.tracking import bridge_gaps, extract_episode, track_recording
    from handfold.truth import match_actions

    start = time.perf_counter()  # what `handfold track` does: stream the colour video and track it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if track is None:
            episode, track = track_recording(folder, config)
        else:
            track = bridge_gaps(track, config.bridge_gap)
            episode = extract_episode(track, config, recording=str(folder))
    seconds = time.perf_counter() - start
    gt = load_ground_truth(folder)
    camera = read_metadata(folder)[0]
    still = np.array([c == "1" for c in gt["still_frames"]])
    rows = match_actions(episode, gt, camera, overlap)
    matches = [(gt["actions"][r["action"]], episode.steps[r["step"]]) for r in rows]

    obs = [f for s in episode.steps for f in (s.observation_before, s.observation_after) if f is not None]
    missing_obs = sum((s.observation_before is None) + (s.observation_after is None) for s in episode.steps)
    samples = []  # for fitting the pinch offset: (landmarks at event, true pixel)
    for a, s in matches:
        samples.append((track.landmarks[s.pick_frame], a["pick"]["pixel"], a["pick"]["world"][2]))
        samples.append((track.landmarks[s.place_frame], a["place"]["pixel"], a["place"]["world"][2]))
    return {"name": folder.parent.name + "/" + folder.name, "frames": track.n_frames, "seconds": seconds,
            "steps": len(episode.steps), "actions": len(gt["actions"]), "matched": len(matches),
            "pick_cm": [r["pick_cm"] for r in rows],
            "frame_errors": [abs(r["grasp_frame_error"]) for r in rows] + [abs(r["release_frame_error"]) for r in rows],
            "place_cm": [r["place_cm"] for r in rows],
            "obs_ok": int(sum(bool(still[f]) for f in obs)), "obs": len(obs) + missing_obs,
            "samples": samples, "camera": camera, "track": track}


def fit_offset(samples: list) -> float:
    """Least-squares offset along the hand axis (units of hand size) that moves tip midpoints onto the truth."""
    from handfold.tracking import INDEX_TIP, MIDDLE_MCP, THUMB_TIP, WRIST

    num = den = 0.0
    for lm, truth, _ in samples:
        if np.isnan(lm[0, 0]):
            continue
        axis = lm[MIDDLE_MCP] - lm[WRIST]
        mid = (lm[THUMB_TIP] + lm[INDEX_TIP]) / 2
        num += float(np.dot(np.array(truth) - mid, axis))
        den += float(np.dot(axis, axis))
    return num / den if den else 0.0


def summarise(results: list[dict]) -> dict:
    pick = np.concatenate([r["pick_cm"] for r in results]) if results else np.zeros(0)
    place = np.concatenate([r["place_cm"] for r in results]) if results else np.zeros(0)
    frames = np.concatenate([r["frame_errors"] for r in results]) if results else np.zeros(0)
    steps = sum(r["steps"] for r in results)
    actions = sum(r["actions"] for r in results)
    matched = sum(r["matched"] for r in results)
    q = lambda v, p: round(float(np.percentile(v, p)), 3) if len(v) else None  # noqa: E731
    return {"recordings": len(results), "actions": actions, "tracked_steps": steps,
            "event_precision": round(matched / steps, 4) if steps else 0.0,
            "event_recall": round(matched / actions, 4) if actions else 0.0,
            "pick_error_cm_median": q(pick, 50), "pick_error_cm_p90": q(pick, 90),
            "place_error_cm_median": q(place, 50), "place_error_cm_p90": q(place, 90),
            "event_frame_error_median": q(frames, 50), "event_frame_error_p90": q(frames, 90),
            "events_within_4_frames": round(float(np.mean(frames <= 4)), 4) if len(frames) else None,
            "observation_frames_ok": round(sum(r["obs_ok"] for r in results) / max(sum(r["obs"] for r in results), 1), 4),
            "frames_per_s": round(sum(r["frames"] for r in results) / sum(r["seconds"] for r in results), 1)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--recordings", default="data/recordings")
    parser.add_argument("--fresh", type=int, default=5, help="fresh recordings with unseen seeds and hands")
    parser.add_argument("--fresh-dir", help="keep (and reuse) the fresh recordings here")
    parser.add_argument("--overlap", type=float, default=0.5,
                        help="a tracked grasp matches a true one when their intervals overlap by this IoU")
    parser.add_argument("--fit-offset", action="store_true")
    parser.add_argument("--grasp", type=float, help="override the grasp threshold")
    parser.add_argument("--release", type=float, help="override the release threshold")
    parser.add_argument("--model-complexity", type=int, help="override MediaPipe's model complexity")
    parser.add_argument("--pick-offset", type=float, help="override the pick offset (hand sizes)")
    parser.add_argument("--place-offset", type=float, help="override the place offset (hand sizes)")
    parser.add_argument("--no-mirror", action="store_true", help="read each frame once, not also mirrored")
    args = parser.parse_args()

    from handfold.tracking import TrackerConfig

    config = TrackerConfig()
    overrides = {"grasp_threshold": args.grasp, "release_threshold": args.release,
                 "model_complexity": args.model_complexity, "pick_offset": args.pick_offset,
                 "place_offset": args.place_offset, "mirror": False if args.no_mirror else None}
    config = replace(config, **{k: v for k, v in overrides.items() if v is not None})
    shipped = sorted(p for p in Path(args.recordings).glob("episode_*") if (p / "recording.json").exists())
    index = Path(args.recordings) / "index.json"
    train = set()
    if index.exists():
        train = {e["name"] for e in json.loads(index.read_text())["episodes"] if e["split"] == "train"}
    with tempfile.TemporaryDirectory() as tmp:
        fresh_dir = Path(args.fresh_dir or tmp)
        fresh_dir.mkdir(parents=True, exist_ok=True)
        fresh = record_fresh(fresh_dir, args.fresh) if args.fresh else []
        fitted = None
        if args.fit_offset:
            fit_on = [p for p in shipped if p.name in train]
            zero = replace(config, pick_offset=0.0, place_offset=0.0)
            samples = [s for p in fit_on for s in evaluate(p, zero, args.overlap)["samples"]]
            fitted = {"pick": fit_offset(samples[0::2]), "place": fit_offset(samples[1::2]),
                      "fitted_on": [p.name for p in fit_on], "events": len(samples) // 2}
            _log(f"offsets fitted on {len(fit_on)} training recordings ({len(samples) // 2} actions): "
                 f"pick {fitted['pick']:.4f}, place {fitted['place']:.4f} hand sizes")
            config = replace(config, pick_offset=fitted["pick"], place_offset=fitted["place"])
        results = {"train": [], "validation": [], "fresh": []}
        groups = (("train", [p for p in shipped if p.name in train]),
                  ("validation", [p for p in shipped if p.name not in train]), ("fresh", fresh))
        for group, folders in groups:
            for p in folders:
                r = evaluate(p, config, args.overlap)
                results[group].append(r)
                _log(f"{r['name']}: {r['matched']}/{r['actions']} actions matched, {r['steps']} tracked, "
                     f"pick median {np.median(r['pick_cm']) if r['pick_cm'] else float('nan'):.2f} cm, "
                     f"observations ok {r['obs_ok']}/{r['obs']}, {r['frames'] / r['seconds']:.0f} frames/s")
    everything = results["train"] + results["validation"] + results["fresh"]
    if not everything:
        print("no recordings to measure", file=sys.stderr)
        return 2
    out = {"cores": os.cpu_count(), **summarise(everything),
           **{group: summarise(results[group]) if results[group] else None for group in results},
           "pick_offset": config.pick_offset, "place_offset": config.place_offset, "offsets_fitted": fitted,
           "thresholds": list(config.thresholds), "model_complexity": config.model_complexity,
           "mirror": config.mirror,
           "match_interval_iou": args.overlap}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
