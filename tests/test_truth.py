"""handfold.truth: tracked steps are matched to true actions by their grasp intervals, once each."""

import numpy as np
import pytest

from handfold.tracking import Episode, Step
from handfold.truth import match_actions
from handfold.world import Camera


def _step(grasp, release, pick, place):
    return Step(pick=list(pick), place=list(place), grasp_frame=grasp, release_frame=release, pick_frame=grasp,
                place_frame=release, observation_before=None, observation_after=None, before_interval=None,
                after_interval=None, confidence=1.0)


def _truth_point(camera, pixel):
    xy = camera.pixel_to_table(np.array(pixel, dtype=float), 0.0)[:2]
    return {"pixel": list(pixel), "world": [float(xy[0]), float(xy[1]), 0.0]}


def test_steps_match_true_actions_by_interval_overlap_once_each():
    camera = Camera()
    truth = {"actions": [
        {"pinch_close_frame": 10, "pinch_open_frame": 30, "pick": _truth_point(camera, (300, 240)),
         "place": _truth_point(camera, (340, 240))},
        {"pinch_close_frame": 60, "pinch_open_frame": 80, "pick": _truth_point(camera, (250, 200)),
         "place": _truth_point(camera, (250, 260))},
        {"pinch_close_frame": 120, "pinch_open_frame": 140, "pick": _truth_point(camera, (400, 300)),
         "place": _truth_point(camera, (380, 300))}]}
    episode = Episode("rec", [480, 640], [
        _step(12, 31, (303, 244), (340, 240)),   # the first action, 5 px off at the pick
        _step(35, 50, (0, 0), (0, 0)),           # between actions: overlaps none
        _step(62, 79, (250, 200), (250, 266)),   # the second, 6 px off at the place
        _step(100, 200, (400, 300), (380, 300)),  # overlaps the third by IoU 0.2 only
    ], [], {})
    rows = match_actions(episode, truth, camera)
    assert [(r["action"], r["step"]) for r in rows] == [(0, 0), (1, 2)]
    first, second = rows
    assert (first["grasp_frame_error"], first["release_frame_error"]) == (2, 1)
    assert first["pick_px"] == pytest.approx(5.0) and first["place_cm"] == pytest.approx(0.0, abs=1e-9)
    metres_per_px = camera.config.distance / camera.config.fx
    assert first["pick_cm"] == pytest.approx(5.0 * metres_per_px * 100, rel=1e-6)
    assert second["place_cm"] == pytest.approx(6.0 * metres_per_px * 100, rel=1e-6)
    assert [r["action"] for r in match_actions(episode, truth, camera, overlap=0.2)] == [0, 1, 2]
    with pytest.raises(ValueError, match="overlap"):
        match_actions(episode, truth, camera, overlap=0.0)


def test_one_step_is_not_counted_for_two_actions():
    camera = Camera()
    point = _truth_point(camera, (300, 240))
    truth = {"actions": [{"pinch_close_frame": 10, "pinch_open_frame": 30, "pick": point, "place": point},
                         {"pinch_close_frame": 12, "pinch_open_frame": 32, "pick": point, "place": point}]}
    episode = Episode("rec", [480, 640], [_step(11, 31, (300, 240), (300, 240))], [], {})
    assert [r["action"] for r in match_actions(episode, truth, camera)] == [0]


def test_compare_episodes_pairs_two_trackings_of_one_take():
    """A second tracking of the same take (a copy through another file format) is scored with the
    first standing in for the truth: pairs by grasp overlap, offsets signed copy minus original."""
    from handfold.truth import compare_episodes, episode_as_truth

    camera = Camera()
    original = Episode("rec", [480, 640], [_step(10, 30, (300, 240), (340, 240)),
                                           _step(60, 80, (250, 200), (250, 260))], [], {})
    copy = Episode("copy", [480, 640], [_step(5, 8, (0, 0), (0, 0)),          # a spurious short grasp first
                                        _step(11, 30, (303, 244), (340, 240)),
                                        _step(60, 82, (250, 200), (256, 268))], [], {})
    truth = episode_as_truth(original, camera)
    assert truth["actions"][1]["pinch_close_frame"] == 60 and truth["actions"][1]["place"]["pixel"] == [250, 260]
    rows = compare_episodes(original, copy, camera)
    assert [(r["action"], r["step"]) for r in rows] == [(0, 1), (1, 2)]
    assert [(r["grasp_frame_error"], r["release_frame_error"]) for r in rows] == [(1, 0), (0, 2)]
    assert [r["pick_px"] for r in rows] == pytest.approx([5.0, 0.0])
    assert [r["place_px"] for r in rows] == pytest.approx([0.0, 10.0])
    metres_per_px = camera.config.distance / camera.config.fx  # on the table, straight below the camera
    assert rows[1]["place_cm"] == pytest.approx(10 * metres_per_px * 100, rel=0.02)
