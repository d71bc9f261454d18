"""Synthetic demonstration videos: the hand, the choreography, and recorded episodes."""

import numpy as np
import pytest

from handfold.recording import load_ground_truth, open_recording
from handfold.synthetic import EpisodeSpec, HandKinematics, HandStyle, open_pose, pinch_pose, record_episode
from handfold.synthetic.generate import record_demonstrations


@pytest.mark.parametrize("right", [True, False])
def test_pinch_closes_and_open_hand_is_open(right):
    kin = HandKinematics(HandStyle(right=right))
    assert abs(kin.tip_gap(pinch_pose(kin.style))) < 0.002
    assert 0.07 < kin.tip_gap(open_pose()) < 0.11


def test_left_hand_mirrors_the_right():
    right = HandKinematics(HandStyle(right=True, sleeve=None))
    left = HandKinematics(HandStyle(right=False, sleeve=None))
    r_index, r_thumb = right.tips(open_pose())
    l_index, l_thumb = left.tips(open_pose())
    flip = np.array([1.0, -1.0, 1.0])
    assert np.allclose(l_index, r_index * flip, atol=1e-6) and np.allclose(l_thumb, r_thumb * flip, atol=1e-6)
    assert r_thumb[1] > 0 > l_thumb[1]  # thumb on +y for a right hand, palm down


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    out = tmp_path_factory.mktemp("syn") / "ep"
    record_episode(EpisodeSpec(seed=4, max_actions=2), out)
    return out


def test_episode_streams_and_ground_truth(episode):
    rec = open_recording(episode)
    gt = load_ground_truth(episode)
    assert rec.n_frames == gt["frames"] == len(gt["hand_visibility"])
    assert len(gt["actions"]) == 2
    assert rec.camera.width == 320 and rec.camera.height == 240
    for a in gt["actions"]:
        start, end = a["observation_before"]
        assert end - start >= 15 and a["observation_after"][0] > a["pinch_open_frame"] > a["pinch_close_frame"] > end
        # the hand is out of view in the still frames and in view while it pinches
        assert set(gt["hand_visibility"][start:end]) == {"0"}
        assert gt["hand_visibility"][a["pinch_close_frame"]] != "0"
        # the true pick lies on the cloth's surface as the camera saw it before the action (within
        # 2 px: the demonstrator often picks the cloth's very edge)
        u, v = np.round(a["pick"]["pixel"]).astype(int)
        k = rec.depth_index_near(end - 1, within=(start, end))
        height = rec.camera.distance - rec.depth(k)[v - 2:v + 3, u - 2:u + 3]
        z = a["pick"]["world"][2]  # the top of what the fingers took
        if a["grasp_width"] < 0.01:  # a top-layer pinch: the pads met on the visible surface
            assert np.min(np.abs(height - z)) < 0.004
        else:  # a wide grasp closes above the highest layer within its reach
            assert np.min(height) <= z + 0.004
        assert np.any(rec.ir[end - 1][v - 2:v + 3, u - 2:u + 3] > rec.camera.ir_threshold)


def test_pads_meet_on_the_pick_point():
    from handfold.synthetic.choreography import Choreographer
    from handfold.world import ClothWorld, smooth
    from handfold.world.actions import pick_and_place

    world = ClothWorld(seed=0)
    world.set_state(smooth(world, 0))
    kin = HandKinematics(HandStyle())
    chor = Choreographer(world.camera, kin, np.random.default_rng(0))
    before = world.state.copy()
    result = pick_and_place(world.sim, world.state, np.array([0.05, 0.02]), np.array([-0.05, 0.0]),
                            record_every=4)
    script = chor.action(before.positions, result, world.state.positions, 0, world.config.sim.dt * 4)
    close = script.frames[script.pinch_close].hand
    kin.set_pose(kin.data, close.pose, close.wrist, close.quat)
    index, thumb = kin.data.site("index_tip").xpos, kin.data.site("thumb_tip").xpos
    assert np.linalg.norm((index + thumb) / 2 - result.pick) < 0.006
    assert abs(kin.tip_gap(close.pose)) < 0.002
    opened = script.frames[script.pinch_open + 2].hand
    assert kin.tip_gap(opened.pose) > 0.005


def test_same_seed_same_recording(episode, tmp_path):
    again = tmp_path / "again"
    record_episode(EpisodeSpec(seed=4, max_actions=2), again)
    a, b = open_recording(episode), open_recording(again)
    assert load_ground_truth(episode) == load_ground_truth(again)
    assert np.array_equal(a.depth_units, b.depth_units)
    assert np.array_equal(a.rgb, b.rgb)


def test_interrupted_recording_leaves_no_episode(tmp_path):
    def interrupt(_frames):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        record_episode(EpisodeSpec(seed=1, max_actions=1), tmp_path / "ep", progress=interrupt)
    assert list(tmp_path.iterdir()) == []


def test_bad_output_path(tmp_path):
    with pytest.raises(FileNotFoundError):
        record_episode(EpisodeSpec(seed=1, max_actions=1), tmp_path / "no" / "such" / "ep")
    (tmp_path / "taken").mkdir()
    with pytest.raises(FileExistsError):
        record_episode(EpisodeSpec(seed=1, max_actions=1), tmp_path / "taken")
    with pytest.raises(ValueError):
        record_demonstrations(tmp_path / "set", episodes=0)


def test_the_seeing_demonstrator_records_and_a_recording_by_another_is_not_reused(tmp_path):
    from handfold.synthetic.generate import _complete

    with pytest.raises(ValueError, match="demonstrator must be one of"):
        EpisodeSpec(seed=1, demonstrator="telepath")
    out = tmp_path / "ep"
    summary = record_episode(EpisodeSpec(seed=4, max_actions=1, demonstrator="seeing"), out)
    assert summary["actions"] == 1
    assert open_recording(out).info["source"]["demonstrator"] == "seeing"
    assert _complete(out, 4, "seeing") and not _complete(out, 4, "oracle") and not _complete(out, 5, "seeing")


SHIPPED = __import__("pathlib").Path(__file__).resolve().parents[1] / "data" / "recordings"


@pytest.mark.skipif(not (SHIPPED / "episode_003").exists(), reason="shipped recordings missing")
def test_the_shipped_recordings_are_what_todays_code_records():
    """Stale data is caught: replaying the recorder's world and demonstrator for one shipped episode
    (without rendering the hand) gives its first frame's depth and its first actions, as recorded.

    The simulation's floats differ between CPUs, and the cloth amplifies the difference from action
    to action: replayed on an Intel Xeon, the AMD-recorded episode_003 matched exactly for two
    actions, then parted by 3 mm at the third place and by 1 cm by the sixth. So the test checks
    what a CPU does not move: frame 0 in the recording's 0.25 mm depth units, and the first two
    actions to 0.5 mm (a changed rule moves a pull by centimetres)."""
    import json

    from handfold.synthetic.generate import DEFAULT_DEMONSTRATOR, RECORDING_CAMERA
    from handfold.world import ClothWorld, SeeingDemonstrator, crumpled
    from handfold.world.config import WorldConfig

    path = SHIPPED / "episode_003"
    source = json.loads((path / "recording.json").read_text())["source"]
    truth = load_ground_truth(path)  # a test may read the ground truth
    assert source["demonstrator"] == DEFAULT_DEMONSTRATOR == "seeing"
    world = ClothWorld(WorldConfig(camera=RECORDING_CAMERA), seed=source["seed"])
    assert source["world"] == world.config.to_dict()
    world.set_state(crumpled(world, source["seed"]))
    first = world.render(noise=False)  # the hand enters from outside the view: frame 0 is the cloth alone
    np.testing.assert_array_equal(open_recording(path).depth_units[0], world.camera.depth_to_uint16(first.depth))
    seeing = SeeingDemonstrator.for_world(world, seed=source["seed"], max_actions=source["max_actions"])
    for recorded in truth["actions"][:2]:
        action = seeing.step(world)
        assert action.phase == recorded["phase"]
        np.testing.assert_allclose(action.pick, recorded["pick"]["table"], atol=5e-4)
        np.testing.assert_allclose(action.place, recorded["place"]["table"], atol=5e-4)
        assert action.grasp_width == pytest.approx(recorded["grasp_width"], abs=1e-3)


# --------------------------------------------------------------------------- gestures
@pytest.mark.parametrize("right", [True, False])
def test_gesture_poses_are_the_postures_they_name(right):
    """The fist and the thumbs-up fold every finger into the palm, the pointing hand all but the
    index; the cloth pinch leaves a cloth's thickness between the pads; the lateral pinch puts the
    thumb's tip against the side of the index's last phalanx, not on its pad."""
    from handfold.synthetic.hand import (CLOTH_GAP, cloth_pinch_pose, fist_pose, lateral_pinch_pose, open_palm_pose,
                                         pointing_pose, thumbs_up_pose)

    style = HandStyle(right=right)
    kin = HandKinematics(style)

    def tip_to_knuckle(pose, finger):
        kin.set_pose(kin.data, pose)
        return np.linalg.norm(kin.data.site(f"{finger}_tip").xpos - kin.data.body(f"{finger}_1").xpos)

    straight = {f: tip_to_knuckle(open_palm_pose(), f) for f in ("index", "middle", "ring", "little")}
    for pose in (fist_pose(style), thumbs_up_pose()):
        assert all(tip_to_knuckle(pose, f) < 0.45 * straight[f] for f in straight)
    pointing = pointing_pose(style)
    assert tip_to_knuckle(pointing, "index") > 0.95 * straight["index"]
    assert all(tip_to_knuckle(pointing, f) < 0.45 * straight[f] for f in ("middle", "ring", "little"))
    assert kin.tip_gap(thumbs_up_pose()) > 0.05 and kin.tip_gap(open_palm_pose()) > 0.09
    assert kin.tip_gap(cloth_pinch_pose(style)) == pytest.approx(CLOTH_GAP, abs=0.0005)
    lateral = lateral_pinch_pose(style)
    kin.set_pose(kin.data, lateral)
    thumb = kin.data.site("thumb_tip").xpos.copy()
    start, end, radius = kin._phalanx("index", 3)
    along = np.dot(thumb - start, end - start) / np.dot(end - start, end - start)
    off_axis = np.linalg.norm(thumb - (start + along * (end - start)))
    assert 0.2 < along < 0.8  # beside the last phalanx, not at its tip
    assert off_axis == pytest.approx(radius + kin._radii["thumb"], abs=0.001)  # touching it
    side = (thumb - start)[1] * (1 if right else -1)
    assert side > 0.005  # on the thumb's side of the index
    grip = kin.side_grasp_point(lateral)
    assert np.linalg.norm(grip - thumb) == pytest.approx(kin._radii["thumb"], abs=0.001)


def test_gesture_poses_are_cached_and_demonstrations_keep_their_pinch():
    """The demonstrations' choreographer still holds the cloth with the solved pads-touching pinch,
    between the pads (what the shipped recordings were made with), unless told otherwise."""
    from handfold.synthetic.choreography import Choreographer
    from handfold.synthetic.hand import cloth_pinch_pose
    from handfold.world import ClothWorld

    style = HandStyle()
    kin = HandKinematics(style)
    chor = Choreographer(ClothWorld(seed=0).camera, kin, np.random.default_rng(0))
    assert chor.pinch is pinch_pose(style) and np.array_equal(chor.grasp_local, kin.grasp_point(pinch_pose(style)))
    assert cloth_pinch_pose(style) is cloth_pinch_pose(style)
    other = Choreographer(ClothWorld(seed=0).camera, kin, np.random.default_rng(0), pinch=cloth_pinch_pose(style),
                          grasp_of=kin.side_grasp_point)
    assert np.allclose(other.grasp_local, kin.side_grasp_point(cloth_pinch_pose(style)))
    assert (other.speed, other.heading) == (chor.speed, chor.heading)  # the same draws from the generator


@pytest.fixture(scope="module")
def gesture_clips(tmp_path_factory):
    from handfold.synthetic.gestures import GestureSpec, record_gesture

    out = tmp_path_factory.mktemp("gestures")
    record_gesture(GestureSpec("fist", seed=5, style=HandStyle(right=False), hold=0.6), out / "fist")
    record_gesture(GestureSpec("cloth_pinch", seed=6, hold=0.6), out / "pinch")
    return out


def test_a_gesture_clip_is_a_recording_with_no_action(gesture_clips):
    rec, gt = open_recording(gesture_clips / "fist"), load_ground_truth(gesture_clips / "fist")
    assert rec.info["source"]["generator"] == "handfold.synthetic.gestures" and gt["gesture"] == "fist"
    assert gt["actions"] == [] and rec.n_frames == gt["frames"] == len(gt["hand_visibility"])
    (a, b), (c, d) = gt["still_intervals"]
    start, end = gt["gesture_frames"]
    assert b <= start < end <= c and end - start == 9  # 0.6 s at 15 fps
    assert set(gt["hand_visibility"][a:b]) == set(gt["hand_visibility"][c:d]) == {"0"}
    assert set(gt["hand_visibility"][start:end]) == {"2"}  # the whole hand in view while it holds the fist
    assert gt["still_frames"][a:b] == "1" * (b - a)


def test_a_cloth_pinch_clip_has_one_pick_and_place(gesture_clips):
    gt = load_ground_truth(gesture_clips / "pinch")
    (action,) = gt["actions"]
    assert action["gesture"] == "cloth_pinch" and not action["missed_grasp"]
    assert action["observation_before"][1] <= action["pinch_close_frame"] < action["pinch_open_frame"]
    assert action["pinch_open_frame"] < action["observation_after"][0]
    moved = np.linalg.norm(np.subtract(action["place"]["table"], action["pick"]["table"]))
    assert 0.05 < moved < 0.11


def test_gesture_specs_are_checked():
    from handfold.synthetic.gestures import GestureSpec, gesture_pose

    with pytest.raises(ValueError, match="gesture must be one of"):
        GestureSpec("wave", seed=0)
    with pytest.raises(ValueError, match="hold"):
        GestureSpec("fist", seed=0, hold=0.0)
    with pytest.raises(ValueError, match="gesture must be one of"):
        gesture_pose("wave", HandStyle())
