"""The tracker: pinch events, still frames, episodes, the hard cases, and a real recording."""

import itertools
import json
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from handfold.tracking import (HAND_SIZE_MEMORY, Episode, HandTrack, PinchEvent, TrackerConfig, TrackingError,
                               TrackingWarning, bridge_gaps, detect_pinches, extract_episode, hand_size,
                               merge_short_releases, pinch_point, plausible_hands, scene_cuts, select_hand,
                               still_runs, track_hands, track_recording)

RECORDINGS = Path(__file__).resolve().parents[1] / "data" / "recordings"


#: A hand pointing up, wrist at the origin, middle knuckle 50 px up (its size), held like a pinch:
#: the index bent forward to the thumb, the other three fingers lightly tucked (pixels, u right, v down).
_HAND = np.array([[0, 0], [-12, -8], [-20, -20], [-24, -32], [0, -80],  # wrist, thumb (tip set by `hand`)
                  [-8, -48], [-10, -62], [-10, -72], [0, -80],  # index (tip set by `hand`)
                  [0, -50], [0, -64], [0, -72], [0, -78],  # middle
                  [8, -47], [9, -60], [10, -67], [10, -72],  # ring
                  [16, -42], [18, -52], [19, -58], [20, -62]], dtype=float)  # little


def hand(gap: float, at=(100.0, 200.0)) -> np.ndarray:
    """Fake landmarks: a hand of size 50 px pointing up, thumb and index tips `gap` hand sizes apart."""
    lm = _HAND + np.asarray(at, dtype=float)
    lm[4] = (at[0] - 25 * gap, at[1] - 80)
    lm[8] = (at[0] + 25 * gap, at[1] - 80)
    return lm


def fake_track(gaps: list, still_before=10, still_after=10) -> HandTrack:
    """A track: `still_before` empty still frames, the hand with these pinch gaps (None: lost), empty again."""
    frames = [None] * still_before + list(gaps) + [None] * still_after
    lm = np.stack([np.full((21, 2), np.nan) if g is None else hand(g) for g in frames])
    detected = np.array([g is not None for g in frames])
    motion = np.where(detected, 5.0, 0.1)
    return HandTrack(lm, detected, detected.astype(int), np.where(detected, 0.95, np.nan), motion, (240, 320))


def test_hysteresis_and_debounce():
    sig = np.array([1.1] * 5 + [0.3] * 6 + [0.9] + [0.3] * 6 + [1.1] * 5)  # one flicker open mid-carry
    assert detect_pinches(sig, 0.45, 0.72, debounce=2) == [PinchEvent(5, 18)]
    # without debouncing the flicker splits the grasp in two
    assert len(detect_pinches(sig, 0.45, 0.72, debounce=1)) == 2


def test_a_release_shorter_than_the_merge_gap_is_one_grasp():
    sig = np.array([1.1] * 5 + [0.3] * 6 + [1.4] * 4 + [0.3] * 6 + [1.1] * 5)  # 4 frames "open" mid-carry
    events = detect_pinches(sig, 0.45, 0.72, debounce=2)
    assert len(events) == 2
    assert merge_short_releases(events, max_gap=6) == [PinchEvent(5, 21)]
    assert merge_short_releases(events, max_gap=3) == events


def test_between_thresholds_changes_nothing():
    sig = np.array([1.1] * 4 + [0.6] * 10 + [1.1] * 4)  # hovering between grasp and release
    assert detect_pinches(sig, 0.45, 0.72) == []


def test_video_ending_mid_grasp_drops_that_action():
    track = fake_track([1.1] * 5 + [0.3] * 8 + [1.1] * 5 + [1.1] * 5 + [0.3] * 8, still_after=0)
    with pytest.warns(TrackingWarning, match="ends during a grasp"):
        episode = extract_episode(track)
    assert len(episode.steps) == 1 and any("ends during a grasp" in w for w in episode.warnings)


def test_short_tracking_loss_is_bridged():
    gaps = [1.1] * 5 + [0.3] * 4 + [None] * 3 + [0.3] * 4 + [1.1] * 5
    track = bridge_gaps(fake_track(gaps), max_gap=4)
    assert track.bridged.sum() == 3 and track.present[15:18].all()
    episode = extract_episode(track)
    assert len(episode.steps) == 1  # the grasp survived the loss
    long_gap = bridge_gaps(fake_track([1.1] * 5 + [None] * 10 + [1.1] * 5), max_gap=4)
    assert not long_gap.bridged.any()


def test_no_hand_at_all_is_a_clear_error():
    track = fake_track([], still_before=30, still_after=0)
    with pytest.raises(TrackingError, match="no hand"):
        extract_episode(track)
    frames = np.full((6, 240, 320, 3), 128, np.uint8)  # real MediaPipe on empty frames
    with pytest.raises(TrackingError, match="no hand"):
        extract_episode(track_hands(frames))


def test_hand_that_never_leaves_is_reported():
    track = fake_track([1.1] * 5 + [0.3] * 6 + [1.1] * 8 + [0.3] * 6 + [1.1] * 5, still_before=10, still_after=0)
    with pytest.warns(TrackingWarning, match="never left the view"):
        episode = extract_episode(track)
    assert len(episode.steps) == 2
    assert episode.steps[0].observation_before is not None and episode.steps[0].observation_after is None
    assert episode.steps[1].observation_before is None
    assert episode.complete_steps() == []
    assert any("action 2" in w for w in episode.warnings)


def test_two_hands_follow_the_tracked_one():
    a, b = hand(1.1, at=(50, 200)), hand(0.3, at=(250, 200))
    config = TrackerConfig()
    assert select_hand([a, b], previous=None, config=config, width=320) == 1  # the pinching one
    assert select_hand([a, b], previous=hand(1.0, at=(55, 195)), config=config, width=320) == 0


def test_pixel_mode_like_the_papers_code():
    config = TrackerConfig(mode="pixels")
    assert config.thresholds == (30.0, 45.0)
    with pytest.raises(ValueError, match="below"):
        TrackerConfig(grasp_threshold=0.8, release_threshold=0.7)


def test_still_runs_need_no_hand_and_no_motion():
    track = fake_track([1.1] * 5, still_before=8, still_after=3)
    assert still_runs(track, threshold=0.5, min_frames=6) == [(0, 8)]


def test_a_scene_changed_with_no_hand_moving_takes_the_view_before_it_away():
    """Two actions with a cut between them (the cloth moved out of view): the second action's view
    before is the still scene after the cut; where MediaPipe reads a motionless "hand" on the cloth
    after the cut, that scene is no still run, and the view before the cut is refused, not taken."""
    action = [1.1] * 5 + [0.3] * 6 + [1.1] * 5
    frames = [None] * 10 + action + [None] * 10 + [None] * 10 + action + [None] * 10
    cut = 10 + len(action) + 10

    def track(phantom: bool) -> HandTrack:
        seen = [g is not None or (phantom and cut < k < cut + 10) for k, g in enumerate(frames)]
        lm = np.stack([hand(1.1 if g is None else g) if s else np.full((21, 2), np.nan) for g, s in zip(frames, seen)])
        detected = np.array(seen)
        motion = np.where([g is not None for g in frames], 5.0, 0.1)
        motion[cut] = 60.0  # the whole cloth changes in one frame
        return HandTrack(lm, detected, detected.astype(int), np.where(detected, 0.95, np.nan), motion, (240, 320))

    plain = track(phantom=False)
    runs = still_runs(plain, 1.5, 6)
    assert scene_cuts(plain, runs, 1.5, 6) == [cut]
    steps = extract_episode(plain).steps
    assert [s.before_interval for s in steps] == [[0, 10], [cut + 1, cut + 10]] and all(s.complete for s in steps)
    with pytest.warns(TrackingWarning, match="scene changed at frame"):
        steps = extract_episode(track(phantom=True)).steps
    assert steps[0].complete and steps[1].observation_before is None and steps[1].observation_after is not None
    # a hand coming into view keeps the image changing: no cut where a still scene ends with it
    assert scene_cuts(fake_track(action), still_runs(fake_track(action), 1.5, 6), 1.5, 6) == []


def test_pinch_point_offset_moves_along_the_hand():
    lm = hand(0.0)
    assert np.allclose(pinch_point(lm), lm[8])
    assert np.allclose(pinch_point(lm, -0.1), lm[8] + np.array([0.0, 5.0]))  # towards the wrist


def test_episode_round_trip(tmp_path):
    episode = extract_episode(fake_track([1.1] * 5 + [0.3] * 6 + [1.1] * 5))
    path = episode.save(tmp_path / "episode.json")
    again = Episode.load(path)
    assert again == episode
    with pytest.raises(ValueError, match="not a handfold episode"):
        Episode.from_dict({"steps": []})


@pytest.mark.skipif(not (RECORDINGS / "episode_003").exists(), reason="shipped recordings missing")
def test_real_recording_matches_ground_truth():
    from handfold.recording import load_ground_truth, open_recording

    path = RECORDINGS / "episode_003"  # a recording MediaPipe reads cleanly (data/README.md says which do not)
    gt = load_ground_truth(path)  # a test may read the ground truth; the tracker never does
    end = gt["actions"][1]["observation_after"][1]  # the first two actions
    episode, track = track_recording(path, max_frames=end)
    assert len(episode.steps) == 2
    camera = open_recording(path).camera
    still = gt["still_frames"]
    for step, truth in zip(episode.steps, gt["actions"][:2]):
        assert abs(step.grasp_frame - truth["pinch_close_frame"]) <= 3
        assert abs(step.release_frame - truth["pinch_open_frame"]) <= 3
        metres_per_px = camera.distance / camera.fx
        assert np.linalg.norm(np.array(step.pick) - truth["pick"]["pixel"]) * metres_per_px < 0.03
        assert still[step.observation_before] == "1" and still[step.observation_after] == "1"
        assert 0 < step.confidence <= 1
    # the observation after an action is the latest settled frame before the hand comes back, so
    # one still interval between two actions gives them the same frame
    first, second = episode.steps
    assert first.observation_after == first.after_interval[1] - 1 - TrackerConfig().observation_margin
    assert first.observation_after == second.observation_before


def test_a_hand_far_smaller_than_the_followed_one_is_ignored():
    real, small = (hand(0.1), 0.9), (hand(0.1, at=(0.0, 0.0)) * 0.3, 0.9)  # sizes 50 and 15 px
    assert hand_size(real[0]) == pytest.approx(50.0) and hand_size(small[0]) == pytest.approx(15.0)
    history = [50.0] * (HAND_SIZE_MEMORY // 10)
    def kept(*args):
        return [next(i for i, c in enumerate((small, real)) if c is k) for k in plausible_hands(*args)]

    assert kept([small, real], history, 0.5) == [1]
    assert kept([small], history, 0.5) == []
    assert kept([small, real], history[:-1], 0.5) == [0, 1]  # too little history yet
    assert kept([small, real], history, 0.0) == [0, 1]  # the test switched off
    with pytest.raises(ValueError, match="min_hand_scale"):
        TrackerConfig(min_hand_scale=1.0)


@pytest.mark.skipif(not (RECORDINGS / "episode_001").exists(), reason="shipped recordings missing")
def test_a_false_small_hand_between_two_pulls_does_not_join_them():
    """episode_001: with no hand in view after its third pull, MediaPipe "tracks" a hand a third of
    the real one's size on the cloth, tips together; read as a hand, it made the third and fourth
    pulls one grasp (frames 166-245)."""
    from handfold.recording import load_ground_truth

    path = RECORDINGS / "episode_001"
    truth = load_ground_truth(path)["actions"][2:4]  # a test may read the ground truth; the tracker never does
    with pytest.warns(TrackingWarning, match="under 50% of the followed hand's size"):
        episode, _ = track_recording(path, max_frames=truth[1]["observation_after"][1])
    grasps = [(s.grasp_frame, s.release_frame) for s in episode.steps]
    assert len(grasps) == 4
    for (close, open_), t in zip(grasps[2:], truth):
        assert abs(close - t["pinch_close_frame"]) <= 3 and abs(open_ - t["pinch_open_frame"]) <= 3
    joined = track_recording(path, replace(TrackerConfig(), min_hand_scale=0.0), max_frames=260)[0]
    assert [(s.grasp_frame, s.release_frame) for s in joined.steps][2] == (166, 245)  # the defect, test off


@pytest.mark.skipif(not (RECORDINGS / "episode_000").exists(), reason="shipped recordings missing")
def test_track_cli(tmp_path):
    out = tmp_path / "ep.json"
    done = subprocess.run([sys.executable, "-m", "handfold", "track", str(RECORDINGS / "episode_000"),
                           "--out", str(out), "--max-frames", "200"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    data = json.loads(out.read_text())
    assert data["format"] == "handfold-episode" and len(data["steps"]) >= 1
    assert data["config"]["mirror"] is True
    done = subprocess.run([sys.executable, "-m", "handfold", "track", str(RECORDINGS / "episode_000"),
                           "--out", str(out), "--max-frames", "120", "--no-mirror"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["config"]["mirror"] is False


def test_track_recording_needs_a_positive_frame_count(tmp_path):
    with pytest.raises(ValueError, match="max_frames"):
        track_recording(tmp_path, max_frames=0)


def test_track_cli_bad_input(tmp_path):
    done = subprocess.run([sys.executable, "-m", "handfold", "track", str(tmp_path / "nothing")],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "does not exist" in done.stderr


def test_tracking_and_the_world_do_not_import_torch():
    code = ("import sys, handfold.tracking, handfold.recording, handfold.world, handfold.synthetic, "
            "handfold.synthetic.gestures, handfold.synthetic.corrections; "
            "sys.exit('torch' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_mirrored_reading_is_averaged_with_the_same_hand_only():
    from handfold.tracking import average_mirrored

    plain, same, other = hand(0.5, at=(100, 200)), hand(0.3, at=(104, 198)), hand(0.3, at=(260, 200))
    assert np.allclose(average_mirrored(plain, [other, same]), (plain + same) / 2)
    assert np.array_equal(average_mirrored(plain, [other]), plain)  # another hand: not averaged
    assert np.array_equal(average_mirrored(plain, []), plain)


@pytest.mark.skipif(not (RECORDINGS / "episode_003").exists(), reason="shipped recordings missing")
def test_mirrored_reading_keeps_a_pinch_on_time():
    """The reading averaged with the mirrored image's finds the pinch within 3 frames of the truth.
    (The recordings made before 2026-12-20 held a pinch whose plain reading MediaPipe started 4
    frames late on an AMD EPYC and 2 early on an Intel Xeon, which the average put on time. On
    today's, the plain reading is within 3 frames on the first three actions of all 15, and the
    average is within a frame of it: here one closer, 1 against 2, on an AMD EPYC.)"""
    from handfold.recording import load_ground_truth

    path = RECORDINGS / "episode_003"
    truth = load_ground_truth(path)["actions"][1]  # read by the test only
    end = truth["observation_after"][1]
    plain, _ = track_recording(path, TrackerConfig(mirror=False), max_frames=end)
    both, _ = track_recording(path, max_frames=end)
    plain_error = abs(plain.steps[1].grasp_frame - truth["pinch_close_frame"])
    both_error = abs(both.steps[1].grasp_frame - truth["pinch_close_frame"])
    assert both_error <= 3 and abs(both_error - plain_error) <= 2


def test_a_mirrored_reading_maps_back_to_the_plain_pixels():
    from types import SimpleNamespace

    from handfold.tracking import _hands_seen

    def result(xs):
        marks = SimpleNamespace(landmark=[SimpleNamespace(x=x, y=0.25) for x in xs])
        handed = SimpleNamespace(classification=[SimpleNamespace(score=0.9)])
        return SimpleNamespace(multi_hand_landmarks=[marks], multi_handedness=[handed])

    xs = np.linspace(0.1, 0.6, 21)
    width, height = 320, 240
    (plain, score), = _hands_seen(result(xs), width, height, mirrored=False)
    (mirrored, _), = _hands_seen(result(1.0 - xs), width, height, mirrored=True)  # the same hand, mirrored
    assert score == 0.9 and np.allclose(plain, mirrored)
    assert np.allclose(plain[:, 0], xs * width - 0.5) and np.allclose(plain[:, 1], 0.25 * height - 0.5)
    assert _hands_seen(SimpleNamespace(multi_hand_landmarks=None), width, height, mirrored=True) == []


def test_track_recordings_writes_one_episode_per_folder_and_keeps_the_warnings_in_it(tmp_path):
    import warnings as _warnings

    from handfold.tracking import Episode, TrackingWarning, track_recordings

    recording = Path(__file__).resolve().parents[1] / "data" / "recordings" / "episode_000"
    with _warnings.catch_warnings(record=True) as caught:
        _warnings.simplefilter("always")
        files = track_recordings([recording], tmp_path / "episodes", progress=False)
    assert files == [tmp_path / "episodes" / "episode_000.json"]
    episode = Episode.load(files[0])
    assert episode.recording == str(recording) and len(episode.complete_steps()) >= 3
    assert episode.warnings and not [w for w in caught if issubclass(w.category, TrackingWarning)]


# --------------------------------------------------------------------------- posture
GESTURE_LANDMARKS = Path(__file__).resolve().parent / "data" / "gesture_landmarks.json"
NOT_PINCHES = {"fist", "thumbs_up", "pointing", "open_palm", "no_hand"}
PINCHES = {"cloth_pinch", "lateral_pinch", "shipped_pinch"}


def fixture_track(grasp: dict) -> HandTrack:
    """A HandTrack of one grasp's frames as MediaPipe read them (tests/data/gesture_landmarks.json)."""
    lm = np.array([np.full((21, 2), np.nan) if f is None else f for f in grasp["landmarks"]], dtype=float)
    detected = np.array(grasp["detected"])
    n = len(lm)
    return HandTrack(lm, detected, detected.astype(int), np.where(detected, 0.9, np.nan), np.full(n, 5.0),
                     (240, 320), ~np.isnan(lm[:, 0, 0]) & ~detected)


def posture_faults(config: TrackerConfig) -> dict[str, list]:
    from handfold.tracking import grasp_posture, pinch_signal, posture_fault

    faults: dict[str, list] = {}
    for grasp in json.loads(GESTURE_LANDMARKS.read_text())["grasps"]:
        track = fixture_track(grasp)
        posture = grasp_posture(track, pinch_signal(track, config), PinchEvent(0, track.n_frames),
                                config.grasp_threshold)
        faults.setdefault(grasp["label"], []).append(posture_fault(posture, config))
    return faults


def test_the_posture_test_refuses_fists_thumbs_up_pointing_and_open_hands_and_keeps_pinches():
    """On landmarks MediaPipe read from rendered gesture clips and shipped recordings: every grasp of
    a fist, a thumbs-up, a pointing hand or an open hand (and the shipped grasp with no hand in view)
    is refused, every pinch kept (pads touching, a cloth's thickness apart, the thumb against the
    side of the index, and the shipped pinches nearest a threshold)."""
    faults = posture_faults(TrackerConfig())
    assert set(faults) == NOT_PINCHES | PINCHES
    for label in NOT_PINCHES:
        assert all(f is not None for f in faults[label]), (label, faults[label])
    for label in PINCHES:
        assert faults[label] == [None] * len(faults[label]), (label, faults[label])
    # each test refuses something on its own
    reasons = " ".join(f for label in NOT_PINCHES for f in faults[label])
    for words in ("seen in only", "index is folded", "index is straight", "other three fingers"):
        assert words in reasons


def test_each_posture_threshold_matters():
    """Relaxing the seen share, the index reach or the other fingers' extension alone lets some
    non-pinch through. The index fold refuses what the other fingers' test also refuses on these
    clips; it is what still refuses a fist or a thumbs-up when that test is relaxed (for hands that
    pinch with the other fingers folded)."""
    relaxed = {"min_seen": 0.0, "index_reach_max": 10.0, "others_min": 0.01}
    for name, value in relaxed.items():
        faults = posture_faults(replace(TrackerConfig(), **{name: value}))
        assert any(f is None for label in NOT_PINCHES for f in faults[label]), name
    no_others = posture_faults(replace(TrackerConfig(), others_min=0.01))
    neither = posture_faults(replace(TrackerConfig(), others_min=0.01, index_fold_min=0.01))
    for label in ("fist", "thumbs_up"):
        assert all(f is not None for f in no_others[label]), label
        assert any(f is None for f in neither[label]), label


def test_a_fist_read_by_mediapipe_is_no_action_unless_the_posture_test_is_off():
    """A whole clip as the tracker sees it: still frames, the hand closing into a fist (a grasp by
    the tip distance alone), opening, leaving; MediaPipe's landmarks of a fist in between."""
    grasps = json.loads(GESTURE_LANDMARKS.read_text())["grasps"]
    fist = next(g for g in grasps if g["label"] == "fist" and all(g["detected"]))
    pinch = next(g for g in grasps if g["label"] == "cloth_pinch")

    def clip(grasp: dict) -> HandTrack:
        held = fixture_track(grasp)
        open_hand = np.stack([hand(1.2, at=tuple(held.landmarks[0, 0]))] * 6)
        lm = np.concatenate([np.full((10, 21, 2), np.nan), open_hand, held.landmarks, open_hand,
                             np.full((10, 21, 2), np.nan)])
        detected = ~np.isnan(lm[:, 0, 0])
        motion = np.where(detected, 5.0, 0.1)
        return HandTrack(lm, detected, detected.astype(int), np.where(detected, 0.9, np.nan), motion, (240, 320))

    with pytest.warns(TrackingWarning, match="not held like a pinch"):
        with pytest.raises(TrackingError, match="no complete pinch"):
            extract_episode(clip(fist))
    assert len(extract_episode(clip(fist), TrackerConfig(posture=False)).steps) == 1
    assert len(extract_episode(clip(pinch)).steps) == 1


def test_posture_features_are_ratios_of_the_hand():
    from handfold.tracking import hand_posture

    lm = hand(0.3)
    fold, reach, others = hand_posture(lm)
    assert np.allclose(hand_posture(lm * 2.5 + 40.0), (fold, reach, others))  # any scale and place
    turned = (lm - lm[0]) @ np.array([[0.0, -1.0], [1.0, 0.0]]) + lm[0]
    assert np.allclose(hand_posture(turned), (fold, reach, others))  # any direction
    assert fold > 1 and 0.3 < reach < 0.9 and others > 1.2
    assert all(np.isnan(hand_posture(np.zeros((21, 2)))))
    with pytest.raises(ValueError, match="min_seen"):
        TrackerConfig(min_seen=1.5)


def test_a_grasp_through_a_lost_hand_is_refused():
    """A pinch that closes, then has no hand for most of its frames, is what a hand closing into a
    fist gives (MediaPipe loses the fist); a loss short enough to be bridged is still a pinch."""
    lost = fake_track([1.1] * 5 + [0.3] * 3 + [None] * 12 + [0.3] * 2 + [1.1] * 5)
    with pytest.warns(TrackingWarning, match="seen in only"):
        with pytest.raises(TrackingError):
            extract_episode(bridge_gaps(lost, 4))
    assert len(extract_episode(bridge_gaps(lost, 4), TrackerConfig(posture=False)).steps) == 1


def test_a_hand_lost_before_it_lets_go_keeps_its_step_and_says_so():
    """A pinch carried fast to the image's edge, where MediaPipe loses the hand for 8 frames before
    the fingers open (episode_000's second fold): the action is found, its place is the last held
    reading (mid-carry), and the step and a warning say for how many frames the hand was unseen; a
    loss the tracker bridges leaves `place_unseen` at 0."""
    def carried(lost: int) -> HandTrack:
        gaps = [None] * 10 + [1.1] * 5 + [0.3] * 14 + [None] * lost + [1.1] * 5 + [None] * 10
        lm = np.stack([np.full((21, 2), np.nan) if g is None else hand(g, at=(100.0 + 4 * k, 200.0))
                       for k, g in enumerate(gaps)])
        detected = np.array([g is not None for g in gaps])
        track = HandTrack(lm, detected, detected.astype(int), np.where(detected, 0.95, np.nan),
                          np.where(detected, 5.0, 0.1), (240, 320))
        return bridge_gaps(track, TrackerConfig().bridge_gap)

    lost = carried(8)
    with pytest.warns(TrackingWarning, match="lost the hand for 8 frames before the pinch opened"):
        episode = extract_episode(lost)
    step, = episode.steps
    assert step.place_unseen == 8 and step.place_frame == 28  # the last frame of the held pinch
    assert step.place[0] == pytest.approx(np.mean(lost.landmarks[28, [4, 8], 0]), abs=3.0)
    assert step.release_frame > 28 + 8
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrackingWarning)  # a bridged loss: nothing to warn about
        bridged, = extract_episode(carried(3)).steps
    assert bridged.place_unseen == 0
    # the episode file keeps it
    again = Episode.from_dict(json.loads(json.dumps(episode.to_dict())))
    assert again.steps[0].place_unseen == 8


def test_a_16_by_9_video_is_read_unsqueezed():
    from handfold.tracking import mediapipe_input_size

    config = TrackerConfig()
    assert mediapipe_input_size((240, 320), config) == (320, 240)
    assert mediapipe_input_size((480, 640), config) == (320, 240)
    assert mediapipe_input_size((720, 1280), config) == (320, 180)
    assert mediapipe_input_size((1280, 720), config) == (135, 240)


@pytest.mark.parametrize("height, width, size", [(720, 1280, (320, 180)), (480, 640, (320, 240)),
                                                 (1080, 1920, (320, 180)), (721, 1281, (320, 180)),
                                                 (240, 320, (320, 240))])
def test_downscale_averages_areas_as_one_resize_does(height, width, size):
    """The halving path must give the size asked and the block means a direct INTER_AREA gives, to
    within the one grey level each halving's rounding may move; an exact halving is identical."""
    import cv2

    from handfold.tracking import downscale

    rng = np.random.default_rng(3)
    smooth = cv2.GaussianBlur(rng.integers(0, 256, (height, width, 3), dtype=np.uint8), (0, 0), 3)
    image = np.clip(smooth.astype(int) + rng.integers(-40, 41, smooth.shape), 0, 255).astype(np.uint8)
    direct = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    small = downscale(image, size)
    assert small.shape == (size[1], size[0], 3) and small.dtype == np.uint8
    gap = np.abs(small.astype(int) - direct)
    if (width, height) == (size[0] * 2, size[1] * 2) or (width, height) == size:
        assert gap.max() == 0
    else:  # a misaligned block or swapped channels would move many pixels by far more on this image
        assert gap.max() <= 1


def test_the_pipelined_readings_are_the_one_at_a_time_ones():
    """track_hands runs the plain and mirrored readings on their own threads, ahead of each other;
    each MediaPipe tracker must still see the frames one at a time, in order, as it would alone:
    the same track as feeding the two readings frame by frame."""
    import mediapipe as mp

    from handfold.recording import stream_video
    from handfold.tracking import _hands_seen, average_mirrored, select_hand

    frames = list(itertools.islice(stream_video(RECORDINGS / "episode_000"), 70))
    track = track_hands(frames)
    make = lambda: mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2)  # noqa: E731
    with make() as plain, make() as mirror:
        expected, previous = [], None
        for k, frame in enumerate(frames):
            read = k == 0 or track.motion[k] >= TrackerConfig().still_difference or track.detected[k - 1]
            if not read:
                expected.append(None)
                continue
            seen = _hands_seen(plain.process(frame), 320, 240, mirrored=False)
            seen_m = _hands_seen(mirror.process(np.ascontiguousarray(frame[:, ::-1])), 320, 240, mirrored=True)
            seen, seen_m = (seen, seen_m) if seen else (seen_m, [])
            if not seen:
                expected.append(None)
                continue
            cands = [c for c, _ in seen]
            expected.append(average_mirrored(cands[select_hand(cands, previous, TrackerConfig(), 320)],
                                             [c for c, _ in seen_m]))
            previous = expected[-1]
    for k, lm in enumerate(expected):
        if track.detected[k] or lm is not None:
            assert lm is not None and track.detected[k] and np.array_equal(track.landmarks[k], lm), k


def test_a_rendered_fist_clip_gives_no_action_and_a_cloth_pinch_clip_one(tmp_path):
    """End to end: gesture clips rendered now (a fist, held for a second, then opened; a pinch with
    a cloth's thickness between the pads), read by MediaPipe, tracked. The fist is the clip of the
    threshold set that MediaPipe reads as a pinch by the tip distance (index fold 0.77, other
    fingers 0.89): without the posture test it is an action."""
    from handfold.recording import load_ground_truth, open_recording
    from handfold.synthetic.gestures import GESTURE_STYLES, GestureSpec, record_gesture
    from handfold.truth import match_actions

    record_gesture(GestureSpec("fist", seed=402, style=GESTURE_STYLES[2]), tmp_path / "fist")
    record_gesture(GestureSpec("cloth_pinch", seed=421, style=GESTURE_STYLES[1]), tmp_path / "pinch")
    with pytest.warns(TrackingWarning, match="not held like a pinch"):
        with pytest.raises(TrackingError, match="no complete pinch"):
            track_recording(tmp_path / "fist")
    without, _ = track_recording(tmp_path / "fist", TrackerConfig(posture=False))
    assert len(without.steps) == 1
    episode, _ = track_recording(tmp_path / "pinch")
    rows = match_actions(episode, load_ground_truth(tmp_path / "pinch"), open_recording(tmp_path / "pinch").camera)
    assert len(episode.steps) == 1 and len(rows) == 1 and rows[0]["pick_cm"] < 2.0
