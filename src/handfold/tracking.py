"""From a hand video to pick-and-place actions: MediaPipe Hands, the pinch signal, still frames.

The paper's first stage. For every frame MediaPipe Hands (legacy API, tracking mode) finds the hand's
21 landmarks; the pinch signal is the thumb-tip (4) to index-tip (8) distance divided by the hand's
own size (wrist 0 to middle knuckle 9), so it does not depend on how far the hand is from the
camera. A grasp starts when the signal stays below `grasp_threshold` for `debounce` frames and ends
when it stays above `release_threshold` as long (hysteresis: a flicker in between is ignored). The
pick is the midpoint of the two tips when the pinch closes and the place is the midpoint when it
opens, as in the paper. The observation before an action is the last still frame (no hand, the image
not changing) before the grasp, `observation_margin` frames from its end (an arm just outside
MediaPipe's reach may already be moving at the border); the one after is the last frame of the first
still interval after the release, as far from the release as the hand allows, `observation_margin`
frames from its end: a settling cloth can twitch a few frames into a still interval (on a held-out
recording the 5th frame of one was not truly still), and the paper's code waited for 30 still frames
at 30 fps.

A pinch is thumb tip meeting index tip with the hand not closed: a fist, a thumbs-up or a pointing
hand bring the two tips together too (or MediaPipe reads them so). So a grasp only counts when the
hand holds it like a pinch (`grasp_posture`, `posture_fault`): MediaPipe saw the hand through most
of the grasp, the index is neither folded into the palm nor straight, and the other three fingers
are not all folded.

Nothing here imports torch, and nothing reads a synthetic recording's ground truth.
"""

from __future__ import annotations

import itertools
import json
import math
import warnings
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import cv2
import numpy as np

from .checks import FieldError, json_object, number, number_list

THUMB_TIP, INDEX_TIP, WRIST, MIDDLE_MCP = 4, 8, 0, 9
INDEX_MCP, INDEX_PIP = 5, 6
#: (knuckle, tip) landmarks of the middle, ring and little fingers.
OTHER_FINGERS = ((9, 12), (13, 16), (17, 20))


class TrackingError(ValueError):
    """The video cannot give an episode (no hand at all, no complete action); says why."""


class TrackingWarning(UserWarning):
    """Something in the video needed a judgement call (two hands, an action dropped, ...)."""


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker parameters; the defaults are the measured ones (docs/design.md, section 2).

    MediaPipe reads frames scaled to fit `input_width` x `input_height`, aspect ratio kept
    (`mediapipe_input_size`). `mode` "normalized" thresholds the tip distance divided by hand size;
    "pixels" thresholds the raw tip distance in pixels of a 640-wide image, like the paper's code
    (30 px), for comparison.

    A grasp starts when the normalised distance stays below `grasp_threshold` and ends when it stays
    above `release_threshold`, for `debounce` frames each: a hysteresis, because MediaPipe's reading
    of a held pinch wavers. `still_difference` is the largest block-mean grey-level change between
    frames that still counts as a still scene. A still scene that changes in one frame and is still
    again at once (for `still_min_frames` frames, a hand seen or not) was changed by no hand in view:
    the cloth was moved by someone out of view (a robot, in a correction recording) or the video was
    cut (`scene_cuts`); an action whose still view before lies before such a change has no view of
    the cloth it picked. The pick and place offsets (see `pinch_point`) are
    fitted by `benchmarks/tracking.py --fit-offset` on the shipped training recordings.

    `mirror`: MediaPipe also reads every frame mirrored left-right (a second tracker, in its own
    tracking mode, run beside the first on another core) and the two readings of the followed hand
    are averaged: its hand model reads a right hand in the mirror as a left one, so the two readings
    err differently. A frame where only one reading finds a hand takes that reading alone.

    `posture`: a grasp counts only when the hand holds it like a pinch (`posture_fault`): thumb and
    index tips also meet, or are read to, in a fist, a thumbs-up or a pointing hand. Each test is a
    median over the frames the grasp held (pinch signal below the grasp threshold), in ratios of the
    hand's own landmarks, so they hold for any hand size, distance and image size:

    - `min_seen`: the share of the grasp's frames (close to open) with the hand's landmarks (found,
      or bridged across a loss of at most `bridge_gap` frames). A hand closing into a fist reads
      like a pinch on its way, then is lost while it is a fist: the grasp seems to last through
      frames with no hand at all (seen in at most 0.26 of them on the gesture clips). A held pinch
      is seen throughout, unless MediaPipe loses a hand carrying the cloth fast near the image's
      edge (0.69 of one shipped fold): then the step says how long (`Step.place_unseen`).
    - `index_fold_min`: the index tip's distance from the wrist over its middle joint's (PIP): below
      1 the tip is folded back towards the palm, as in a fist or a thumbs-up; a pinching index
      reaches forward to the thumb.
    - `index_reach_max`: the index tip's distance from its knuckle over the hand size: a straight
      index reaches further than any thumb, so a "pinch" read with a straight index is MediaPipe
      misreading an open hand.
    - `others_min`: the middle, ring and little fingertips' distances from the wrist over their
      knuckles' (mean of the three): near 1 or below they are folded into the palm, as in a fist,
      a thumbs-up or a pointing hand. The limitation: a pinch with those three fingers folded as
      tightly as in a fist is refused too.

    The values are measured (docs/design.md, section 2): MediaPipe's readings of the shipped
    recordings' pinches and of rendered gesture clips (`handfold.synthetic.gestures`).

    `min_hand_scale`: a detected hand smaller (wrist to middle knuckle) than this share of the
    median size of the hand followed in the last `HAND_SIZE_MEMORY` frames that had one is not a hand: with no
    hand in view MediaPipe can keep "tracking" a hand a third of the real one's size on the cloth,
    its thumb and index tips together, which reads as a grasp that swallows the next real one
    (docs/design.md, section 2). Until `HAND_SIZE_MEMORY` // 10 frames have a hand, none is ignored;
    0 ignores none.
    """

    input_width: int = 320
    input_height: int = 240
    model_complexity: int = 1
    min_detection_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    mode: str = "normalized"
    grasp_threshold: float = 0.65
    release_threshold: float = 0.80
    pixel_grasp_threshold: float = 30.0
    pixel_release_threshold: float = 45.0
    debounce: int = 2
    merge_gap: int = 6
    min_grasp_frames: int = 4
    bridge_gap: int = 4
    still_difference: float = 1.5
    still_min_frames: int = 6
    observation_margin: int = 2
    pick_offset: float = -0.062
    place_offset: float = -0.137
    mirror: bool = True
    posture: bool = True
    min_seen: float = 0.5
    index_fold_min: float = 0.85
    index_reach_max: float = 0.85
    others_min: float = 1.15
    min_hand_scale: float = 0.5

    def __post_init__(self) -> None:
        if self.mode not in ("normalized", "pixels"):
            raise ValueError(f"mode must be 'normalized' or 'pixels', got {self.mode!r}")
        lo, hi = self.thresholds
        if not lo < hi:
            raise ValueError(f"the grasp threshold ({lo}) must lie below the release threshold ({hi})")
        if self.merge_gap < 0:
            raise ValueError(f"merge_gap must be >= 0, got {self.merge_gap}")
        if self.debounce < 1 or self.bridge_gap < 0 or self.still_min_frames < 1 or self.observation_margin < 0:
            raise ValueError("debounce and still_min_frames must be >= 1, bridge_gap and observation_margin >= 0")
        if not 0 <= self.observation_margin < self.still_min_frames:
            raise ValueError("observation_margin must lie in [0, still_min_frames)")
        if not 0.0 <= self.min_seen <= 1.0:
            raise ValueError(f"min_seen is a share of frames in [0, 1], got {self.min_seen}")
        if not (0.0 < self.index_fold_min and 0.0 < self.index_reach_max and 0.0 < self.others_min):
            raise ValueError("the posture thresholds (index_fold_min, index_reach_max, others_min) must be positive")
        if not 0.0 <= self.min_hand_scale < 1.0:
            raise ValueError(f"min_hand_scale is a share of the followed hand's size in [0, 1), got {self.min_hand_scale}")

    @property
    def thresholds(self) -> tuple[float, float]:
        if self.mode == "pixels":
            return self.pixel_grasp_threshold, self.pixel_release_threshold
        return self.grasp_threshold, self.release_threshold


# --------------------------------------------------------------------------- per frame
@dataclass
class HandTrack:
    """What MediaPipe saw, per frame: landmarks in the video's pixels (NaN where no hand)."""

    landmarks: np.ndarray  # (T, 21, 2) u, v in video pixels
    detected: np.ndarray  # (T,) bool: MediaPipe returned a plausible hand (`min_hand_scale`; before bridging)
    hands: np.ndarray  # (T,) int: how many plausible hands MediaPipe returned
    score: np.ndarray  # (T,) handedness confidence of the tracked hand (NaN where none)
    motion: np.ndarray  # (T,) largest block-mean grey-level change from the previous frame
    image_size: tuple[int, int]  # (height, width) of the video
    bridged: np.ndarray | None = None  # (T,) bool: landmarks filled in across a short gap

    def __post_init__(self) -> None:
        if self.bridged is None:
            self.bridged = np.zeros(len(self.detected), dtype=bool)

    @property
    def n_frames(self) -> int:
        return len(self.detected)

    @property
    def present(self) -> np.ndarray:
        """Frames with landmarks (detected or bridged)."""
        return ~np.isnan(self.landmarks[:, 0, 0])


def _frame_motion(prev: np.ndarray | None, frame: np.ndarray) -> tuple[float, np.ndarray]:
    """Image change from the previous frame: the largest mean absolute grey-level difference over
    blocks of ~1/20 of the image, so an arm moving at the border counts as much as one in the middle."""
    grey = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY) if frame.ndim == 3 else frame
    small = cv2.resize(grey, (160, 120), interpolation=cv2.INTER_AREA).astype(np.float32)
    if prev is None:
        return math.inf, small
    blocks = cv2.resize(np.abs(small - prev), (20, 15), interpolation=cv2.INTER_AREA)
    return float(blocks.max()), small


def _pinch_value(lm: np.ndarray, config: TrackerConfig, width: int) -> float:
    tips = np.linalg.norm(lm[THUMB_TIP] - lm[INDEX_TIP])
    if config.mode == "pixels":
        return float(tips * 640.0 / width)
    size = np.linalg.norm(lm[WRIST] - lm[MIDDLE_MCP])
    return float(tips / size) if size > 1e-6 else math.nan


def _hands_seen(result, width: int, height: int, mirrored: bool) -> list[tuple[np.ndarray, float]]:
    """MediaPipe's hands as (landmarks in the video's pixels, handedness score) pairs."""
    if not result.multi_hand_landmarks:
        return []
    hands = []
    for marks, handed in zip(result.multi_hand_landmarks, result.multi_handedness):
        lm = np.array([[p.x * width - 0.5, p.y * height - 0.5] for p in marks.landmark])
        if mirrored:
            lm[:, 0] = width - 1 - lm[:, 0]
        hands.append((lm, float(handed.classification[0].score)))
    return hands


def average_mirrored(lm: np.ndarray, mirrored: list[np.ndarray]) -> np.ndarray:
    """The followed hand's landmarks averaged with the mirrored reading of the same hand.

    The same hand is the mirrored reading whose wrist lies within one hand size of `lm`'s; with
    none (the mirrored tracker lost the hand or followed another), `lm` is returned unchanged.
    """
    lm = np.asarray(lm, dtype=np.float64)
    if lm.shape != (21, 2) or any(np.shape(m) != (21, 2) for m in mirrored):
        raise ValueError("hand landmarks must be (21, 2) arrays of pixels")
    if not mirrored:
        return lm
    size = np.linalg.norm(lm[WRIST] - lm[MIDDLE_MCP])
    gaps = [np.linalg.norm(m[WRIST] - lm[WRIST]) for m in mirrored]
    k = int(np.argmin(gaps))
    return (lm + mirrored[k]) / 2 if gaps[k] <= size else lm


def select_hand(candidates: list[np.ndarray], previous: np.ndarray | None, config: TrackerConfig,
                width: int) -> int:
    """Which of several detected hands to follow: the one nearest the last tracked hand's wrist,
    or, with nothing to follow, the one closest to a pinch."""
    if len(candidates) == 1:
        return 0
    if previous is not None:
        return int(np.argmin([np.linalg.norm(c[WRIST] - previous[WRIST]) for c in candidates]))
    return int(np.argmin([_pinch_value(c, config, width) for c in candidates]))


#: Frames a tracker may read ahead of the slower one before the oldest reading is taken in.
READ_AHEAD = 8
#: Frames with a hand whose median hand size `TrackerConfig.min_hand_scale` compares a detection with.
HAND_SIZE_MEMORY = 300


def hand_size(landmarks: np.ndarray) -> float:
    """A hand's size in pixels: wrist to middle-finger knuckle."""
    lm = np.asarray(landmarks, dtype=np.float64)
    return float(np.linalg.norm(lm[WRIST] - lm[MIDDLE_MCP]))


def plausible_hands(candidates: list, sizes: Sequence[float], scale: float) -> list:
    """The candidates (landmarks first, as `_hands_seen` gives them) at least `scale` times the
    median of `sizes` (the followed hand's recent sizes); all of them while `sizes` holds fewer
    than `HAND_SIZE_MEMORY` // 10 or `scale` is 0."""
    if scale <= 0 or len(sizes) < HAND_SIZE_MEMORY // 10:
        return list(candidates)
    least = scale * float(np.median(sizes))
    return [c for c in candidates if hand_size(c[0]) >= least]


def mediapipe_input_size(image_size: tuple[int, int], config: TrackerConfig) -> tuple[int, int]:
    """(width, height) of the image MediaPipe reads for frames of `image_size` (height, width): the
    frame scaled to fit `config.input_width` x `input_height` with its aspect ratio kept, so a 4:3
    video is read at exactly that size and a 16:9 one at 320 x 180: a hand squeezed to 4:3 is read
    worse (docs/design.md, section 2)."""
    h, w = image_size
    scale = min(config.input_width / w, config.input_height / h)
    return max(1, round(w * scale)), max(1, round(h * scale))


def downscale(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`image` shrunk to `size` (width, height) by area averaging, halved first while the size left
    stays a whole multiple of `size`: OpenCV halves an image about seven times faster than it
    averages 4 x 4 blocks in one go, so a 1280 x 720 frame costs 0.2 ms instead of 1.4. Each halving
    rounds, so the result may differ from one direct `INTER_AREA` by one grey level, no more. An
    image already of that size comes back as it is (not a copy).
    """
    width, height = size
    while image.shape[1] % (2 * width) == 0 and image.shape[0] % (2 * height) == 0:
        image = cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2), interpolation=cv2.INTER_AREA)
    if (image.shape[1], image.shape[0]) != (width, height):
        image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    return image


def _reading(process: Callable[[np.ndarray], Any], image: np.ndarray, mirrored: bool) -> Any:
    """One MediaPipe reading of `image` (flipped left-right first when `mirrored`), on a worker thread."""
    return process(cv2.flip(image, 1) if mirrored else image)


def track_hands(frames: Iterable[np.ndarray], config: TrackerConfig | None = None, n_frames: int | None = None,
                progress: bool = False) -> HandTrack:
    """Run MediaPipe Hands over RGB frames (uint8, H x W x 3) and return the followed hand's landmarks.

    MediaPipe is skipped on frames that are still and follow a frame without a hand (nothing there
    to find, and it saves a third of the time on a demonstration video). A frame of another size
    than MediaPipe's input (`mediapipe_input_size`) is shrunk to it once (`downscale`), and the
    still-scene test reads the shrunk image, so it means the same at any video size.

    The plain and the mirrored reading each run on a worker thread of their own (MediaPipe releases
    the GIL), in frame order, so each MediaPipe tracker sees exactly the frames it would one frame at
    a time, and the faster one runs up to `READ_AHEAD` frames ahead instead of waiting for the other
    on every frame. Only a still frame waits for the readings before it: whether MediaPipe reads it
    depends on whether the frame before it had a hand.
    """
    import mediapipe as mp  # imported here so that importing this module stays light
    from tqdm import tqdm

    config = config or TrackerConfig()
    input_size = None
    landmarks, detected, hands_n, scores, motion = [], [], [], [], []
    state: dict = {"prev_lm": None, "had_hand": False, "two_hands": 0, "too_small": 0}
    sizes: deque = deque(maxlen=HAND_SIZE_MEMORY)  # the followed hand's recent sizes (pixels)
    size = None
    pending: deque = deque()  # (plain reading, mirrored reading or None) of the frames in flight, in order

    def tracker():
        return mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2,
                                        model_complexity=config.model_complexity,
                                        min_detection_confidence=config.min_detection_confidence,
                                        min_tracking_confidence=config.min_tracking_confidence)

    def record(lm: np.ndarray | None, n: int = 0, score: float = math.nan) -> None:
        state["had_hand"] = lm is not None
        state["prev_lm"] = lm if lm is not None else state["prev_lm"]
        if lm is not None:
            sizes.append(hand_size(lm))
        landmarks.append(lm if lm is not None else np.full((21, 2), np.nan))
        detected.append(lm is not None)
        hands_n.append(n)
        scores.append(score)

    def take_oldest() -> None:
        """The oldest frame in flight: its readings combined into the followed hand, recorded."""
        plain, flipped = pending.popleft()
        h, w = size
        seen = _hands_seen(plain.result(), w, h, mirrored=False)
        seen_mirrored = [] if flipped is None else _hands_seen(flipped.result(), w, h, mirrored=True)
        found = len(seen) + len(seen_mirrored)
        seen = plausible_hands(seen, sizes, config.min_hand_scale)
        seen_mirrored = plausible_hands(seen_mirrored, sizes, config.min_hand_scale)
        state["too_small"] += found > 0 and not (seen or seen_mirrored)
        if not seen:
            seen, seen_mirrored = seen_mirrored, []
        if not seen:
            record(None)
            return
        cands = [c for c, _ in seen]
        pick = select_hand(cands, state["prev_lm"], config, w)
        state["two_hands"] += len(cands) > 1
        record(average_mirrored(cands[pick], [c for c, _ in seen_mirrored]), len(cands), seen[pick][1])

    with tracker() as hands, (tracker() if config.mirror else nullcontext()) as mirror, \
            ThreadPoolExecutor(max_workers=1) as plain_pool, \
            (ThreadPoolExecutor(max_workers=1) if config.mirror else nullcontext()) as mirror_pool:
        prev_small = None
        for frame in tqdm(frames, total=n_frames, desc="tracking", unit="frame", disable=not progress):
            frame = np.asarray(frame)
            if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
                raise ValueError(f"frames must be RGB uint8 (H, W, 3), got {frame.dtype} {frame.shape}")
            if size is None:
                size = frame.shape[:2]
                input_size = mediapipe_input_size(size, config)
            elif frame.shape[:2] != size:
                raise ValueError(f"frame size changed from {size} to {frame.shape[:2]}")
            small = downscale(frame, input_size)  # the frame itself when it is already that size
            small = frame.copy() if small is frame else np.ascontiguousarray(small)  # read on other threads
            diff, prev_small = _frame_motion(prev_small, small)
            motion.append(diff)
            if diff < config.still_difference:
                while pending:  # read only if the frame before had a hand: wait for its readings
                    take_oldest()
                if not state["had_hand"]:
                    record(None)
                    continue
            flipped = None if mirror is None else mirror_pool.submit(_reading, mirror.process, small, True)
            pending.append((plain_pool.submit(_reading, hands.process, small, False), flipped))
            while len(pending) > READ_AHEAD:
                take_oldest()
        while pending:
            take_oldest()
    if size is None:
        raise TrackingError("the video has no frames")
    if state["too_small"]:
        warnings.warn(f"{state['too_small']} frames showed only a hand under {config.min_hand_scale:.0%} of the "
                      "followed hand's size (a false detection); they count as frames without a hand",
                      TrackingWarning, stacklevel=2)
    if state["two_hands"]:
        warnings.warn(f"two hands were in view in {state['two_hands']} frames; following the one that pinches "
                      "(nearest the previously tracked hand)", TrackingWarning, stacklevel=2)
    track = HandTrack(np.stack(landmarks), np.array(detected), np.array(hands_n), np.array(scores),
                      np.array(motion), tuple(size))
    return bridge_gaps(track, config.bridge_gap)


def bridge_gaps(track: HandTrack, max_gap: int) -> HandTrack:
    """Fill gaps of at most `max_gap` frames without a hand between two tracked frames (linearly)."""
    lm = track.landmarks.copy()
    present = ~np.isnan(lm[:, 0, 0])
    bridged = np.zeros(len(lm), dtype=bool)
    idx = np.flatnonzero(present)
    for a, b in zip(idx[:-1], idx[1:]):
        gap = b - a - 1
        if 0 < gap <= max_gap:
            for k in range(1, gap + 1):
                t = k / (gap + 1)
                lm[a + k] = (1 - t) * lm[a] + t * lm[b]
                bridged[a + k] = True
    return HandTrack(lm, track.detected, track.hands, track.score, track.motion, track.image_size, bridged)


# --------------------------------------------------------------------------- events
def pinch_signal(track: HandTrack, config: TrackerConfig | None = None) -> np.ndarray:
    """Per frame: tip distance over hand size ("normalized") or in 640-wide pixels ("pixels"); NaN: no hand."""
    config = config or TrackerConfig()
    width = track.image_size[1]
    return np.array([_pinch_value(lm, config, width) if not np.isnan(lm[0, 0]) else math.nan
                     for lm in track.landmarks])


@dataclass(frozen=True)
class PinchEvent:
    """One grasp: the frame the pinch closed and the frame it opened (None: the video ended first)."""

    close: int
    open: int | None


def detect_pinches(signal: np.ndarray, grasp: float, release: float, debounce: int = 2) -> list[PinchEvent]:
    """Grasp/release events by hysteresis: closed after `debounce` frames below `grasp`, open again
    after `debounce` frames above `release`. Frames without a hand (NaN) neither close nor open."""
    events: list[PinchEvent] = []
    closed, run, start, close_frame = False, 0, 0, 0
    for k, value in enumerate(signal):
        if math.isnan(value):
            run = 0
            continue
        crossing = value > release if closed else value < grasp
        if crossing:
            if run == 0:
                start = k
            run += 1
            if run >= debounce:
                if closed:
                    events.append(PinchEvent(close_frame, start))
                else:
                    close_frame = start
                closed, run = not closed, 0
        else:
            run = 0
    if closed:
        events.append(PinchEvent(close_frame, None))
    return events


def merge_short_releases(events: list[PinchEvent], max_gap: int) -> list[PinchEvent]:
    """Join grasps whose release lasted fewer than `max_gap` frames into one grasp.

    A person does not let go and grasp again within a fraction of a second; such a flicker is
    MediaPipe misreading a hand at the image border or half hidden (two "hands", jumping tips), and
    the true action runs from the first close to the last open.
    """
    merged: list[PinchEvent] = []
    for ev in events:
        if merged and merged[-1].open is not None and ev.close - merged[-1].open < max_gap:
            merged[-1] = PinchEvent(merged[-1].close, ev.open)
        else:
            merged.append(ev)
    return merged


def scene_cuts(track: HandTrack, runs: Sequence[tuple[int, int]], threshold: float, min_frames: int) -> list[int]:
    """Frames where a still, hand-free scene (the end of one of `runs`) changed and the image was
    still again over the next `min_frames` frames: the cloth moved without a moving hand in view. A
    hand entering keeps the image changing while it comes; MediaPipe can report a "hand" on a still
    cloth, so the hand count is not consulted after the change."""
    cuts = []
    for _, end in runs:
        after = track.motion[end + 1:end + 1 + min_frames]
        if end < track.n_frames and track.motion[end] >= threshold and len(after) == min_frames \
                and bool(np.all(after < threshold)):
            cuts.append(int(end))
    return cuts


def still_runs(track: HandTrack, threshold: float, min_frames: int) -> list[tuple[int, int]]:
    """[start, end) intervals of >= `min_frames` frames with no hand and almost no image change."""
    still = (~track.present) & (track.hands == 0) & (track.motion < threshold)
    if len(still):
        still[0] = not track.present[0] and track.hands[0] == 0  # nothing to compare the first frame with
    runs, start = [], None
    for k, s in enumerate(np.append(still, False)):
        if s and start is None:
            start = k
        elif not s and start is not None:
            if k - start >= min_frames:
                runs.append((start, k))
            start = None
    return runs


# --------------------------------------------------------------------------- posture
def hand_posture(landmarks: np.ndarray) -> tuple[float, float, float]:
    """One frame's posture features (see `TrackerConfig`): index fold (index tip to wrist over index
    PIP to wrist), index reach (index tip to its knuckle over hand size) and the other three
    fingers' extension (mean of tip to wrist over knuckle to wrist); NaN where a length is zero."""
    lm = np.asarray(landmarks, dtype=float)

    def length(a: int, b: int) -> float:
        return float(np.linalg.norm(lm[a] - lm[b]))

    size, pip = length(WRIST, MIDDLE_MCP), length(WRIST, INDEX_PIP)
    knuckles = [length(WRIST, mcp) for mcp, _ in OTHER_FINGERS]
    if min(size, pip, *knuckles) < 1e-6:
        return math.nan, math.nan, math.nan
    others = float(np.mean([length(WRIST, tip) / k for (_, tip), k in zip(OTHER_FINGERS, knuckles)]))
    return length(WRIST, INDEX_TIP) / pip, length(INDEX_MCP, INDEX_TIP) / size, others


@dataclass(frozen=True)
class GraspPosture:
    """How the hand held one grasp: `seen`, the share of its frames (close to open) with the hand's
    landmarks (found by MediaPipe, or bridged across a short loss), and the medians of
    `hand_posture` over the frames it held."""

    seen: float
    index_fold: float
    index_reach: float
    others: float


def grasp_posture(track: HandTrack, signal: np.ndarray, event: PinchEvent, grasp: float) -> GraspPosture:
    """The posture of the hand over one closed grasp: the features of `hand_posture`, as medians over
    the frames MediaPipe saw the hand with the signal below `grasp` (bridged frames, which are
    interpolations, only where there are no such frames)."""
    end = event.open if event.open is not None else track.n_frames
    frames = np.arange(event.close, end)
    held = frames[np.isfinite(signal[frames]) & (signal[frames] < grasp)]
    seen_held = held[track.detected[held]]
    use = seen_held if seen_held.size else held
    features = np.array([hand_posture(track.landmarks[k]) for k in use]).reshape(-1, 3)
    fold, reach, others = (np.nanmedian(features, axis=0) if np.isfinite(features).any()
                           else (math.nan, math.nan, math.nan))
    seen = float(np.mean(track.present[frames])) if frames.size else 0.0
    return GraspPosture(seen, float(fold), float(reach), float(others))


def posture_fault(posture: GraspPosture, config: TrackerConfig) -> str | None:
    """Why a grasp is not held like a pinch (see `TrackerConfig`), or None when it is."""
    if posture.seen < config.min_seen:
        return f"the hand was seen in only {posture.seen:.0%} of its frames (a hand lost while closed, as a fist is)"
    if not all(map(math.isfinite, (posture.index_fold, posture.index_reach, posture.others))):
        return "its landmarks give no posture"
    if posture.index_fold < config.index_fold_min:
        return f"the index is folded into the palm (index fold {posture.index_fold:.3f} < {config.index_fold_min})"
    if posture.index_reach > config.index_reach_max:
        return f"the index is straight (index reach {posture.index_reach:.3f} > {config.index_reach_max})"
    if posture.others < config.others_min:
        return (f"the other three fingers are folded into the palm (their extension {posture.others:.3f} < "
                f"{config.others_min})")
    return None


# --------------------------------------------------------------------------- episode
@dataclass
class Step:
    """One pick-and-place the tracker extracted (pixels (u, v) of the video; frames indices)."""

    pick: list[float]
    place: list[float]
    grasp_frame: int  # the pinch closed (first frame of the closed run)
    release_frame: int  # the pinch opened (first frame of the open run)
    pick_frame: int  # the frames whose landmarks gave pick and place
    place_frame: int
    observation_before: int | None
    observation_after: int | None
    before_interval: list[int] | None
    after_interval: list[int] | None
    confidence: float
    # frames between `place_frame` and the release with no hand seen (neither found nor bridged
    # across a loss of at most `TrackerConfig.bridge_gap` frames): the hand moved on unseen, so the
    # place is where the carry was, not where the cloth was laid (the dataset drops such a step,
    # `DatasetConfig.max_place_unseen`; in an episode file of version 1 there is none: 0)
    place_unseen: int = 0

    @property
    def complete(self) -> bool:
        return self.observation_before is not None and self.observation_after is not None


#: Version 2 added `Step.place_unseen`.
EPISODE_VERSION = 2


@dataclass
class Episode:
    """What tracking extracted from one recording (docs/design.md section 1), saved as JSON."""

    recording: str
    image_size: list[int]  # (height, width)
    steps: list[Step]
    still_intervals: list[list[int]]
    config: dict
    warnings: list[str] = field(default_factory=list)
    n_frames: int = 0

    def complete_steps(self) -> list[Step]:
        """The steps that have both observations (what a dataset can use)."""
        return [s for s in self.steps if s.complete]

    def to_dict(self) -> dict:
        return {"format": "handfold-episode", "version": EPISODE_VERSION, **asdict(self)}

    @staticmethod
    def from_dict(data: dict, where: str = "episode") -> "Episode":
        """An episode from its JSON, every field checked: a FieldError (a ValueError) names `where`
        and the field, so a hand-edited or damaged file stops before the dataset builder uses it."""
        json_object(data, where)
        if data.get("format") != "handfold-episode":
            raise ValueError(f"{where} is not a handfold episode (missing format: handfold-episode)")
        version = data.get("version", 1)
        if not (isinstance(version, int) and 1 <= version <= EPISODE_VERSION):
            raise FieldError(f"{where}: version {version!r} is not one this handfold reads (1 to {EPISODE_VERSION}); "
                             "is the file from a newer handfold?")
        fields_ = {k: v for k, v in data.items() if k not in ("format", "version")}
        known = set(Episode.__dataclass_fields__)
        missing = sorted({"recording", "image_size", "steps", "still_intervals", "config"} - set(fields_))
        if missing or set(fields_) - known:
            raise FieldError(f"{where}: missing fields {missing}, unknown fields {sorted(set(fields_) - known)}")
        if not isinstance(fields_["recording"], str):
            raise FieldError(f"{where}: recording must be a folder or file name, got {fields_['recording']!r}")
        fields_["image_size"] = _pair(fields_["image_size"], f"{where}: image_size", minimum=1)
        fields_["still_intervals"] = _intervals(fields_["still_intervals"], f"{where}: still_intervals")
        if not isinstance(fields_["config"], dict):
            raise FieldError(f"{where}: config must be an object, got {fields_['config']!r}")
        if not isinstance(fields_.get("warnings", []), list):
            raise FieldError(f"{where}: warnings must be a list of strings")
        if "n_frames" in fields_:
            fields_["n_frames"] = _int(fields_["n_frames"], f"{where}: n_frames")
        if not isinstance(fields_["steps"], list):
            raise FieldError(f"{where}: steps must be a list, got {type(fields_['steps']).__name__}")
        fields_["steps"] = [_step(s, f"{where}: steps[{k}]", version) for k, s in enumerate(fields_["steps"])]
        return Episode(**fields_)

    def save(self, path: str | Path) -> Path:
        from .io import write_json_atomic

        path = Path(path)
        write_json_atomic(path, self.to_dict())
        return path

    @staticmethod
    def load(path: str | Path) -> "Episode":
        """Read an episode file; ValueError (naming the file) when it is not valid JSON or not an episode."""
        try:
            data = json.loads(Path(path).read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"{path} is not valid JSON (truncated?): {err}") from None
        return Episode.from_dict(data, where=str(path))


def _int(value, where: str, minimum: int = 0) -> int:
    return number(value, where, integer=True, minimum=minimum)


def _pair(value, where: str, integer: bool = True, minimum: float | None = 0) -> list:
    return number_list(value, where, length=2, integer=integer, minimum=minimum)


def _intervals(value, where: str) -> list[list[int]]:
    if not isinstance(value, list):
        raise FieldError(f"{where} must be a list of [start, end] frame pairs")
    pairs = [_pair(v, f"{where}[{k}]") for k, v in enumerate(value)]
    for k, (a, b) in enumerate(pairs):
        if b < a:
            raise FieldError(f"{where}[{k}] ends (frame {b}) before it starts (frame {a})")
    return pairs


def _step(data, where: str, version: int = EPISODE_VERSION) -> Step:
    """One step of an episode's JSON (of file format `version`), checked field by field."""
    json_object(data, where)
    names = set(Step.__dataclass_fields__)
    missing = names - set(data) - ({"place_unseen"} if version < 2 else set())
    if missing or set(data) - names:
        raise FieldError(f"{where}: missing fields {sorted(missing)}, unknown {sorted(set(data) - names)}")
    values = dict(data)
    if "place_unseen" in data:
        values["place_unseen"] = _int(data["place_unseen"], f"{where}: place_unseen")
    values["pick"] = _pair(data["pick"], f"{where}: pick", integer=False, minimum=None)
    values["place"] = _pair(data["place"], f"{where}: place", integer=False, minimum=None)
    for name in ("grasp_frame", "release_frame", "pick_frame", "place_frame"):
        values[name] = _int(data[name], f"{where}: {name}")
    for name in ("observation_before", "observation_after"):
        values[name] = None if data[name] is None else _int(data[name], f"{where}: {name}")
    for name in ("before_interval", "after_interval"):
        values[name] = None if data[name] is None else _intervals([data[name]], f"{where}: {name}")[0]
    values["confidence"] = number(data["confidence"], f"{where}: confidence", minimum=0.0, maximum=1.0)
    if values["release_frame"] < values["grasp_frame"]:
        raise FieldError(f"{where}: released (frame {values['release_frame']}) before it grasped "
                         f"(frame {values['grasp_frame']})")
    return Step(**values)


def pinch_point(landmarks: np.ndarray, offset: float = 0.0) -> np.ndarray:
    """Where the pads meet: the thumb-index tip midpoint, moved `offset` hand sizes along the hand.

    MediaPipe reads a pinched index finger as less curled than it is, so the tips land too far out
    along the hand; the offset (negative: back towards the wrist) is measured against ground truth
    by `benchmarks/tracking.py --fit-offset` (one for the pick, one for the place: the hand closes
    and opens differently), in units of the hand's own size (wrist to middle knuckle), so it holds
    for any hand scale, direction and image size.
    """
    lm = np.asarray(landmarks, dtype=float)
    mid = (lm[THUMB_TIP] + lm[INDEX_TIP]) / 2
    return mid + offset * (lm[MIDDLE_MCP] - lm[WRIST])


def _tip_midpoint(track: HandTrack, frame: int, offset: float) -> np.ndarray:
    return pinch_point(track.landmarks[frame], offset)


def _event_landmark_frame(track: HandTrack, frame: int, direction: int, limit: int = 3) -> int:
    """The nearest frame to `frame` (searching `direction`) with landmarks, within `limit` frames."""
    for k in range(limit + 1):
        f = frame + direction * k
        if 0 <= f < track.n_frames and track.present[f]:
            return f
    return frame


def extract_episode(track: HandTrack, config: TrackerConfig | None = None, recording: str = "") -> Episode:
    """Turn a hand track into an Episode: events, pick/place pixels, observation frames, confidence."""
    config = config or TrackerConfig()
    notes: list[str] = []

    def warn(msg: str) -> None:
        notes.append(msg)
        warnings.warn(msg, TrackingWarning, stacklevel=3)

    if not track.detected.any():
        raise TrackingError(f"no hand was found in any of the {track.n_frames} frames "
                            "(is the hand in view, lit, and the video the right way up?)")
    signal = pinch_signal(track, config)
    grasp, release = config.thresholds
    events = merge_short_releases(detect_pinches(signal, grasp, release, config.debounce), config.merge_gap)
    # a carry takes the better part of a second: a pinch that opens again within a few frames is
    # MediaPipe flickering on a hand that is still closing in on the cloth
    flickers = [ev for ev in events if ev.open is not None and ev.open - ev.close < config.min_grasp_frames]
    for ev in flickers:
        warn(f"a {ev.open - ev.close}-frame pinch at frame {ev.close} is too short for an action; ignored")
    events = [ev for ev in events if ev not in flickers]
    if config.posture:
        # thumb and index tips meet (or are read to) in a fist, a thumbs-up, a pointing hand too
        faults = {ev: posture_fault(grasp_posture(track, signal, ev, grasp), config)
                  for ev in events if ev.open is not None}
        for ev, fault in faults.items():
            if fault is not None:
                warn(f"the grasp at frames {ev.close}-{ev.open} is not held like a pinch: {fault}; ignored")
        events = [ev for ev in events if faults.get(ev) is None]
    runs = still_runs(track, config.still_difference, config.still_min_frames)
    cuts = scene_cuts(track, runs, config.still_difference, config.still_min_frames)
    steps: list[Step] = []
    for i, ev in enumerate(events):
        if ev.open is None:
            warn(f"the video ends during a grasp (closed at frame {ev.close}); that action is dropped")
            continue
        close_f = _event_landmark_frame(track, ev.close, +1)
        # the place is read where the pinch last held firmly (below the grasp threshold), before
        # the opening fingers drag the tips' midpoint away
        held = np.flatnonzero(signal[ev.close:ev.open] < grasp)
        open_f = _event_landmark_frame(track, ev.close + int(held[-1]) if held.size else ev.open - 1, -1)
        pick = _tip_midpoint(track, close_f, config.pick_offset)
        place = _tip_midpoint(track, open_f, config.place_offset)
        unseen = int(np.count_nonzero(~track.present[open_f + 1:ev.open]))
        if unseen > config.bridge_gap:
            warn(f"action {len(steps) + 1} (release at frame {ev.open}): MediaPipe lost the hand for {unseen} frames "
                 f"before the pinch opened, so its place (read at frame {open_f}) is where the carry was, not "
                 "where the cloth was laid")
        prev_release = events[i - 1].open if i > 0 and events[i - 1].open is not None else -1
        next_grasp = events[i + 1].close if i + 1 < len(events) else track.n_frames
        before = [r for r in runs if r[1] <= ev.close and r[0] > prev_release]
        after = [r for r in runs if r[0] >= ev.open and r[1] <= next_grasp]
        moved = [k for k in cuts if before and before[-1][1] <= k < ev.close]
        if moved:
            warn(f"action {len(steps) + 1} (grasp at frame {ev.close}): the scene changed at frame {moved[-1]} with no "
                 "hand moving in view, after the last still, hand-free frame before the grasp; that view does not "
                 "show the cloth the hand picked, so the action has no observation before it")
            before = []
        elif not before:
            warn(f"action {len(steps) + 1} (grasp at frame {ev.close}) has no still, hand-free frame before it: "
                 "the hand never left the view")
        if not after:
            warn(f"action {len(steps) + 1} (release at frame {ev.open}) has no still, hand-free frame after it: "
                 "the hand never left the view")
        window = slice(max(ev.close - config.debounce, 0), ev.open + config.debounce)
        margin_close = np.nanmin(signal[ev.close:ev.open]) if ev.open > ev.close else math.nan
        sep = (grasp - margin_close) / grasp if math.isfinite(margin_close) else 0.0
        score = np.nanmean(track.score[window]) if np.isfinite(track.score[window]).any() else 0.0
        bridged = float(np.mean(track.bridged[ev.close:ev.open])) if ev.open > ev.close else 0.0
        confidence = float(np.clip(score, 0, 1) * np.clip(0.5 + sep, 0, 1) * (1 - 0.5 * bridged))
        steps.append(Step(pick=[float(v) for v in pick], place=[float(v) for v in place],
                          grasp_frame=int(ev.close), release_frame=int(ev.open),
                          pick_frame=int(close_f), place_frame=int(open_f),
                          observation_before=int(before[-1][1] - 1 - config.observation_margin) if before else None,
                          observation_after=int(after[0][1] - 1 - config.observation_margin) if after else None,
                          before_interval=list(before[-1]) if before else None,
                          after_interval=list(after[0]) if after else None,
                          confidence=round(confidence, 4), place_unseen=unseen))
    if not steps:
        raise TrackingError(f"the hand was tracked in {int(track.present.sum())} frames but no complete "
                            f"pinch-and-release was found (thresholds {grasp} / {release}, mode {config.mode})")
    return Episode(recording=recording, image_size=list(track.image_size), steps=steps,
                   still_intervals=[list(r) for r in runs], config=asdict(config), warnings=notes,
                   n_frames=track.n_frames)


def track_recording(path: str | Path, config: TrackerConfig | None = None, progress: bool = False,
                    max_frames: int | None = None, allow_truncated: bool = False) -> tuple[Episode, HandTrack]:
    """Track a recording folder (or a plain video file): the Episode and the per-frame track.

    Only the colour video is read, streamed: frames are decoded on another thread while MediaPipe
    reads the previous ones. A video that decodes to far fewer frames than its container declares
    (cut off) raises `recording.TruncatedVideoError`, holding the episode of the frames there were,
    unless `allow_truncated`; then, or for a frame or two fewer, the episode's warnings say so.
    """
    from .recording import TruncatedVideoError, stream_video

    if max_frames is not None and int(max_frames) < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    path = Path(path)
    stream = stream_video(path)
    n = len(stream) or max_frames
    if max_frames is not None and n is not None:
        n = min(n, max_frames)
    frames = iter(stream)
    try:
        track = track_hands(itertools.islice(frames, max_frames), config, n_frames=n, progress=progress)
    finally:
        frames.close()  # stops the decoding thread when only the first frames were wanted
    episode = extract_episode(track, config, recording=str(path))
    episode.warnings.extend(stream.notes)
    if stream.cut_short and not allow_truncated:
        raise TruncatedVideoError(f"{stream.notes[-1]}: the file is cut short or damaged; pass allow_truncated=True "
                                  "(handfold track --allow-truncated) to use the frames there are", episode)
    return episode, track




def track_to_file(recording: str | Path, out: str | Path, config: TrackerConfig | None = None) -> Episode:
    """Track one recording folder (or plain video) and save its episode to `out`, as `handfold
    track` does; the tracker's warnings go into the episode (`Episode.warnings`), not to the screen."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TrackingWarning)
        episode, _ = track_recording(recording, config)
    episode.save(out)
    return episode


def track_recordings(folders: Sequence[str | Path], out_dir: str | Path, config: TrackerConfig | None = None,
                     progress: bool = True) -> list[Path]:
    """Track every recording folder into `out_dir/NAME.json` (NAME: the folder's name); the files,
    in the order given. What notebook 02 and the dataset benchmark do when no tracked episodes exist."""
    from tqdm import tqdm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for folder in tqdm(list(folders), desc="tracking recordings", unit="recording", disable=not progress):
        path = out_dir / f"{Path(folder).name}.json"
        track_to_file(folder, path, config)
        files.append(path)
    return files
