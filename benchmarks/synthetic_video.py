"""Benchmark of the synthetic demonstration videos: rendering speed, MediaPipe detection, size.

    python benchmarks/synthetic_video.py [--episodes 3] [--seed 100] [--max-actions 15]
    python benchmarks/synthetic_video.py --recordings data/recordings   # measure shipped ones

Records `--episodes` episodes into a temporary folder (or reads existing recordings), then runs
MediaPipe Hands (legacy API, tracking mode, the recording's 320x240 frames) on every frame and
compares with the ground truth's per-frame hand visibility. This is a benchmark: it may read the
ground truth. Progress goes to stderr; the last stdout line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def detect(recording: Path, model_complexity: int) -> dict:
    import mediapipe as mp

    from handfold.recording import load_ground_truth, open_recording

    rec = open_recording(recording)
    gt = load_ground_truth(recording)
    visibility = np.array([int(c) for c in gt["hand_visibility"]])
    found = np.zeros(rec.n_frames, dtype=bool)
    start = time.perf_counter()
    with mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2, model_complexity=model_complexity,
                                  min_detection_confidence=0.5, min_tracking_confidence=0.5) as hands:
        for k, frame in enumerate(rec.rgb):
            found[k] = hands.process(frame).multi_hand_landmarks is not None
    ms = (time.perf_counter() - start) / rec.n_frames * 1000
    pinched = np.zeros(rec.n_frames, dtype=bool)
    for a in gt["actions"]:
        pinched[a["pinch_close_frame"]:a["pinch_open_frame"]] = True
    full = visibility == 2
    return {"full": int(full.sum()), "full_found": int(found[full].sum()),
            "pinched_full": int((full & pinched).sum()), "pinched_found": int(found[full & pinched].sum()),
            "empty": int((visibility == 0).sum()), "false_positive": int(found[visibility == 0].sum()),
            "mediapipe_ms": ms, "frames": rec.n_frames,
            "bytes": sum(p.stat().st_size for p in recording.iterdir() if p.is_file())}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=100, help="first episode's seed (away from the shipped 0-14)")
    parser.add_argument("--max-actions", type=int, default=15)
    parser.add_argument("--recordings", help="measure these existing recordings instead of recording new ones")
    parser.add_argument("--model-complexity", type=int, default=1)
    args = parser.parse_args()

    from handfold.synthetic import EpisodeSpec, record_episode

    render_frames, render_s = 0, 0.0
    with tempfile.TemporaryDirectory() as tmp:
        if args.recordings:
            folders = sorted(p for p in Path(args.recordings).iterdir() if (p / "recording.json").exists())
        else:
            folders = []
            for k in range(args.episodes):
                folder = Path(tmp) / f"episode_{k:03d}"
                start = time.perf_counter()
                summary = record_episode(EpisodeSpec(seed=args.seed + k, max_actions=args.max_actions), folder)
                render_s += time.perf_counter() - start
                render_frames += summary["frames"]
                folders.append(folder)
                _log(f"recorded {folder.name}: {summary['frames']} frames, {summary['actions']} actions, "
                     f"{summary['bytes'] / 1e6:.2f} MB")
        results = []
        for folder in folders:
            results.append(detect(folder, args.model_complexity))
            r = results[-1]
            _log(f"{folder.name}: hand found in {r['full_found']}/{r['full']} fully-visible frames, "
                 f"{r['false_positive']} false detections in {r['empty']} empty frames")
    tot = {k: sum(r[k] for r in results) for k in results[0] if k != "mediapipe_ms"}
    out = {
        "cores": os.cpu_count(),
        "episodes": len(results),
        "frames": tot["frames"],
        "frames_per_s": round(render_frames / render_s, 2) if render_s else None,
        "hand_detection_rate": round(tot["full_found"] / max(tot["full"], 1), 4),
        "pinched_detection_rate": round(tot["pinched_found"] / max(tot["pinched_full"], 1), 4),
        "false_detection_rate": round(tot["false_positive"] / max(tot["empty"], 1), 4),
        "mediapipe_ms_per_frame": round(float(np.mean([r["mediapipe_ms"] for r in results])), 2),
        "bytes_per_episode": int(tot["bytes"] / len(results)),
        "model_complexity": args.model_complexity,
        "source": args.recordings or f"recorded seeds {args.seed}..{args.seed + args.episodes - 1}",
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
