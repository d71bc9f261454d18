"""Benchmark of the hand tracker against the synthetic ground truth.

    python benchmarks/tracking.py [--recordings data/recordings] [--fresh 5] [--fresh-dir DIR]
                                  [--gestures 3] [--no-720p]
    python benchmarks/tracking.py --fit-offset      # also re-fit the pinch offset on the training split

Runs `handfold.tracking` on the shipped recordings and on `--fresh` newly generated ones (unseen
seeds 200.., other skin tones, left hands), matches tracked actions with the true ones (their grasp
intervals overlapping by an IoU >= `--overlap`), and reports how far off the event frames are,
event precision / recall, pick and place errors in centimetres on the table, and whether the chosen
observation frames are truly still and hand-free. This is a benchmark: it may read ground truth;
the tracker does not. A place the tracker reports as read before MediaPipe lost the hand
(`Step.place_unseen` past the dataset's `max_place_unseen`, so the dataset drops it) is left out of
the place errors and counted in `places_unseen`, its error in `places_unseen_error_cm`.

Gesture clips (`handfold.synthetic.gestures`, `--gestures` per gesture, seeds 500.., both hands,
every skin tone, recorded fresh into the temporary folder or `--fresh-dir`): `gesture_false_events`
counts the actions tracked on clips of a fist, a thumbs-up, a pointing hand and an open palm (no
pinch: target 0), `cloth_pinch_recall` the share of the true pick-and-places found on clips of a
pinch that holds cloth (pads a cloth's thickness apart, or the thumb against the side of the index;
target 1.0); `..._without_posture` gives the same with the posture test off, on the same readings.

Speed, precisely: `frames_per_s` is the demonstration recordings' frames (shipped and fresh) over
the wall-clock seconds `tracking.track_recording` took on them, one recording after another: the
colour video decoded on its thread, MediaPipe's plain and mirrored readings, events and episode.
Nothing else is timed (recording the fresh clips, reading the ground truth and matching happen
outside). `frames_per_s_720p` is the same for a 1280 x 720, 30 fps demonstration rendered at that
size (seed 250, three actions), decoded at full size. `speed` says how many cores there were, the
load averages before and after, and the share of frames MediaPipe read (still frames after a
frame without a hand are skipped), on which the figure depends.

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


#: The 720p speed clip's camera: the recordings' field of view (vertically) at 1280 x 720.
CAMERA_720P = dict(image_width=1280, image_height=720, fx=900.0, fy=900.0, cx=639.5, cy=359.5)


def record_720p(out: Path) -> Path:
    """A 1280 x 720, 30 fps demonstration (three actions of seed 250) for `frames_per_s_720p`."""
    from handfold.synthetic import SKIN_TONES, EpisodeSpec, HandStyle, Timing, record_episode
    from handfold.world.config import CameraConfig

    folder = out / "episode_720p"
    if not (folder / "recording.json").exists():
        spec = EpisodeSpec(seed=250, max_actions=3, camera=CameraConfig(**CAMERA_720P), timing=Timing(fps=30.0),
                           style=HandStyle(right=True, skin=SKIN_TONES["tan"]))
        summary = record_episode(spec, folder, overwrite=True)
        _log(f"recorded {folder.name}: {summary['frames']} frames at 1280x720, {summary['actions']} actions")
    return folder


def evaluate_gesture(folder: Path, config, overlap: float) -> dict:
    """Track one gesture clip and count its tracked actions, with the posture test and without."""
    from handfold.recording import load_ground_truth, read_metadata, stream_video
    from handfold.tracking import TrackingError, extract_episode, track_hands
    from handfold.truth import match_actions

    gt = load_ground_truth(folder)
    camera = read_metadata(folder)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        track = track_hands(stream_video(folder), config)
        counts = {}
        for posture in (True, False):
            try:
                episode = extract_episode(track, replace(config, posture=posture), recording=str(folder))
            except TrackingError:  # no pinch held like one: no action
                counts[posture] = (0, 0, [])
                continue
            rows = match_actions(episode, gt, camera, overlap)
            counts[posture] = (len(episode.steps), len(rows), [r["pick_cm"] for r in rows])
    a, b = gt["gesture_frames"]
    return {"name": folder.name, "gesture": gt["gesture"], "actions": len(gt["actions"]),
            "steps": counts[True][0], "matched": counts[True][1], "pick_cm": counts[True][2],
            "steps_without_posture": counts[False][0], "matched_without_posture": counts[False][1],
            "seen_in_hold": float(np.mean(track.detected[a:b])) if b > a else 0.0}


def summarise_gestures(results: list[dict]) -> dict:
    """The gesture clips' figures: false events on non-pinches, recall on pinches, per gesture."""
    from handfold.synthetic.gestures import NOT_PINCHES

    gestures = [r for r in results if r["gesture"] in NOT_PINCHES]
    pinches = [r for r in results if r["gesture"] not in NOT_PINCHES]
    true = sum(r["actions"] for r in pinches)
    per = {}
    for r in results:
        g = per.setdefault(r["gesture"], {"clips": 0, "steps": 0, "matched": 0, "steps_without_posture": 0,
                                          "hand_seen_in_hold": []})
        g["clips"] += 1
        for key in ("steps", "matched", "steps_without_posture"):
            g[key] += r[key]
        g["hand_seen_in_hold"].append(round(r["seen_in_hold"], 2))
    picks = [c for r in pinches for c in r["pick_cm"]]
    return {"gesture_clips": len(gestures), "gesture_false_events": sum(r["steps"] for r in gestures),
            "gesture_false_events_without_posture": sum(r["steps_without_posture"] for r in gestures),
            "cloth_pinch_clips": len(pinches),
            "cloth_pinch_recall": round(sum(r["matched"] for r in pinches) / true, 4) if true else None,
            "cloth_pinch_recall_without_posture": (round(sum(r["matched_without_posture"] for r in pinches) / true, 4)
                                                   if true else None),
            "cloth_pinch_extra_steps": sum(r["steps"] - r["matched"] for r in pinches),
            "cloth_pinch_pick_error_cm_median": round(float(np.median(picks)), 3) if picks else None,
            "per_gesture": per}


def mediapipe_share(track, config) -> float:
    """The share of a track's frames MediaPipe read: all but the still ones after a frame with no hand."""
    read = track.motion >= config.still_difference
    read[1:] |= track.detected[:-1]
    return float(np.mean(read))


def evaluate(folder: Path, config, overlap: float, track=None) -> dict:
    """Track one recording (or reuse `track`) and compare with its ground truth."""
    from handfold.dataset import DatasetConfig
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
    unseen = [episode.steps[r["step"]].place_unseen > DatasetConfig().max_place_unseen for r in rows]

    obs = [f for s in episode.steps for f in (s.observation_before, s.observation_after) if f is not None]
    missing_obs = sum((s.observation_before is None) + (s.observation_after is None) for s in episode.steps)
    samples = []  # for fitting the pinch offset: (landmarks at event, true pixel)
    for (a, s), u in zip(matches, unseen):  # an unseen place (NaN landmarks) is not fitted on
        samples.append((track.landmarks[s.pick_frame], a["pick"]["pixel"], a["pick"]["world"][2]))
        samples.append((np.full((21, 2), np.nan) if u else track.landmarks[s.place_frame], a["place"]["pixel"],
                        a["place"]["world"][2]))
    return {"name": folder.parent.name + "/" + folder.name, "frames": track.n_frames, "seconds": seconds,
            "mediapipe_frames": mediapipe_share(track, config) * track.n_frames,
            "steps": len(episode.steps), "actions": len(gt["actions"]), "matched": len(matches),
            "pick_cm": [r["pick_cm"] for r in rows],
            "frame_errors": [abs(r["grasp_frame_error"]) for r in rows] + [abs(r["release_frame_error"]) for r in rows],
            "place_cm": [r["place_cm"] for r, u in zip(rows, unseen) if not u],
            "unseen_place_cm": [r["place_cm"] for r, u in zip(rows, unseen) if u],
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
            "places_unseen": sum(len(r["unseen_place_cm"]) for r in results),
            "places_unseen_error_cm": [round(v, 2) for r in results for v in r["unseen_place_cm"]],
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
    parser.add_argument("--gestures", type=int, default=3, help="gesture clips per gesture (0: none)")
    parser.add_argument("--no-720p", action="store_true", help="skip the 1280x720 speed clip")
    args = parser.parse_args()
    load_start = [round(v, 2) for v in os.getloadavg()]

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
        clips = []
        if args.gestures:
            from handfold.synthetic.gestures import record_gesture_set

            clips = record_gesture_set(fresh_dir / "gestures", per_gesture=args.gestures, seed=500)
        hd = None if args.no_720p else record_720p(fresh_dir)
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
        load_demonstrations = [round(v, 2) for v in os.getloadavg()]
        gesture_results = []
        for p in clips:
            r = evaluate_gesture(p, config, args.overlap)
            gesture_results.append(r)
            _log(f"{r['name']}: {r['steps']} tracked ({r['steps_without_posture']} without the posture test), "
                 f"{r['matched']}/{r['actions']} true actions found, hand seen in {r['seen_in_hold']:.0%} of the hold")
        hd_result = None if hd is None else evaluate(hd, config, args.overlap)
        if hd_result is not None:
            _log(f"{hd.name}: {hd_result['matched']}/{hd_result['actions']} actions matched, "
                 f"{hd_result['frames'] / hd_result['seconds']:.0f} frames/s")
    everything = results["train"] + results["validation"] + results["fresh"]
    if not everything:
        print("no recordings to measure", file=sys.stderr)
        return 2
    demos = summarise(everything)
    speed = {"cores": os.cpu_count(), "frames": sum(r["frames"] for r in everything),
             "seconds": round(sum(r["seconds"] for r in everything), 2),
             "mediapipe_read_share": round(sum(r["mediapipe_frames"] for r in everything)
                                           / sum(r["frames"] for r in everything), 3),
             "load_average_start": load_start, "load_average_after_demonstrations": load_demonstrations,
             "load_average_end": [round(v, 2) for v in os.getloadavg()],
             "measures": "frames / wall seconds of tracking.track_recording (decode thread + MediaPipe plain "
                         "and mirrored + events), demonstration recordings only, one after another"}
    if hd_result is not None:
        speed["720p"] = {"frames": hd_result["frames"], "seconds": round(hd_result["seconds"], 2),
                         "mediapipe_read_share": round(hd_result["mediapipe_frames"] / hd_result["frames"], 3)}
    out = {"cores": os.cpu_count(), **demos,
           "frames_per_s_720p": (round(hd_result["frames"] / hd_result["seconds"], 1) if hd_result else None),
           "720p": summarise([hd_result]) if hd_result else None,
           **(summarise_gestures(gesture_results) if gesture_results else {}),
           **{group: summarise(results[group]) if results[group] else None for group in results},
           "pick_offset": config.pick_offset, "place_offset": config.place_offset, "offsets_fitted": fitted,
           "thresholds": list(config.thresholds), "model_complexity": config.model_complexity,
           "mirror": config.mirror, "posture": config.posture,
           "match_interval_iou": args.overlap, "speed": speed}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
