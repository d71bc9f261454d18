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
