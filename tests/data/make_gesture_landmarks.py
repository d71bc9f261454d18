"""Write tests/data/gesture_landmarks.json: MediaPipe's landmarks over grasps of gestures and pinches.

    python tests/data/make_gesture_landmarks.py [--out tests/data/gesture_landmarks.json]

Records the gesture clips the posture thresholds were chosen on (`record_gesture_set`, seed 400,
five clips per gesture), tracks them with `handfold.tracking.track_hands` (plain and mirrored
readings, averaged), and keeps every grasp the pinch signal closes (before the posture test), frame
by frame from its close to its open: the landmarks in pixels (null where there was no hand) and
whether MediaPipe found the hand. From shipped recordings it keeps the true pinches that lie
nearest a posture threshold, and episode_000's grasp with no hand in view (frames 260-291).
MediaPipe's readings depend a little on the CPU; the file was written on the project's AMD EPYC.

The file holds the readings of the day each grasp was added: the gesture clips and the first five
shipped grasps from the recordings and clips before 2026-12-20 (since re-recorded: their frames are
no longer there), and episode_000's second fold (frames 504-530, the hand lost for 8 frames as it
carries the corner towards the image's edge: seen in 69% of the grasp) from today's recordings,
appended. Run today, the script writes the clips' and recordings' readings of today and says which
listed grasps it no longer finds.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
#: Shipped grasps kept (recording, close frame): the ones nearest a threshold, and a grasp with no hand.
SHIPPED = (("episode_014", 124), ("episode_002", 909), ("episode_012", 295), ("episode_010", 442),
           ("episode_000", 260), ("episode_000", 504))


def grasps(track, config) -> list[tuple[int, int]]:
    """The closed grasps the tracker's events give, before the posture test: (close, open) frames."""
    from handfold.tracking import detect_pinches, merge_short_releases, pinch_signal

    signal = pinch_signal(track, config)
    events = merge_short_releases(detect_pinches(signal, *config.thresholds, config.debounce), config.merge_gap)
    return [(e.close, e.open) for e in events if e.open is not None and e.open - e.close >= config.min_grasp_frames]


def entry(track, close: int, open_: int, label: str, source: str) -> dict:
    lm = track.landmarks[close:open_]
    return {"label": label, "source": source, "frames": [close, open_],
            "detected": [bool(v) for v in track.detected[close:open_]],
            "landmarks": [None if np.isnan(f[0, 0]) else np.round(f, 2).tolist() for f in lm]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(ROOT / "tests" / "data" / "gesture_landmarks.json"))
    args = parser.parse_args()

    from handfold.recording import stream_video
    from handfold.synthetic.gestures import record_gesture_set
    from handfold.tracking import TrackerConfig, track_hands

    config = TrackerConfig()
    out: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for folder in record_gesture_set(Path(tmp), per_gesture=5, seed=400):
            track = track_hands(stream_video(folder), config)
            gesture = folder.name.rsplit("_", 1)[0]
            out += [entry(track, c, o, gesture, f"gesture clip {folder.name}") for c, o in grasps(track, config)]
        for name in sorted({n for n, _ in SHIPPED}):
            track = track_hands(stream_video(ROOT / "data" / "recordings" / name), config)
            for c, o in grasps(track, config):
                if (name, c) in SHIPPED:
                    label = "no_hand" if (name, c) == ("episode_000", 260) else "shipped_pinch"
                    out.append(entry(track, c, o, label, f"data/recordings/{name}"))
    found = {(e["source"].rsplit("/", 1)[-1], e["frames"][0]) for e in out}
    for name, close in SHIPPED:
        if (name, close) not in found:
            print(f"{name}: no grasp closes at frame {close} any more; not written")
    data = {"note": __doc__.strip().splitlines()[0], "image_size": [240, 320], "grasps": out}
    Path(args.out).write_text(json.dumps(data, separators=(",", ":")) + "\n")
    print(f"{len(out)} grasps -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
