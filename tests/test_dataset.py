"""handfold.dataset: observations, labels, augmentation (each transform), heatmaps, storage, loader."""

import json
import shutil
from dataclasses import replace
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from handfold.dataset import (HEATMAP_SIGMA, HEIGHT_RANGE, NOMINAL_CLOTH_PIXELS, AugmentConfig, DatasetConfig, DatasetError,
                              ObservationError, ObservationGeometry, Transform, augment_action,
                              build_dataset, gaussian_heatmap, label_episode, load_dataset, observe,
                              observe_frame, observe_recording, random_negative_pick, random_transform,
                              snap_to_mask, visible_coverage)

SIZE = 64
GEOM = ObservationGeometry(crop=(10, 5, 128), distance=0.7)


def _frame(height_mm=8.0, square=(40, 40, 60, 60), shape=(140, 150)):
    """A synthetic camera frame: a raised square of cloth (bright IR) on the table."""
    depth = np.full(shape, 0.7, np.float32)
    ir = np.full(shape, 12, np.uint8)
    u0, v0, u1, v1 = square
    depth[v0:v1, u0:u1] = 0.7 - height_mm / 1000
    ir[v0:v1, u0:u1] = 180
    return depth, ir


def _blob(size=SIZE, centre=(30, 34), radius=12):
    yy, xx = np.mgrid[0:size, 0:size]
    mask = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= radius**2
    depth = np.where(mask, 0.2 + 0.002 * xx + 0.001 * yy, 0.0).astype(np.float32)
    return depth, mask


# ---------------------------------------------------------------- observation
def test_observation_is_height_over_a_fixed_range_with_background_zero():
    depth, ir = _frame(height_mm=8.0, square=(42, 37, 74, 69))  # 32 px in the crop -> 16 px
    obs = observe(depth, ir, GEOM)
    assert obs.depth.shape == (SIZE, SIZE) and obs.mask.shape == (SIZE, SIZE)
    assert obs.depth.dtype == np.float32 and obs.mask.dtype == bool
    assert obs.mask.sum() == 16 * 16
    np.testing.assert_allclose(obs.depth[obs.mask], 0.008 / HEIGHT_RANGE, atol=1e-4)  # no edge darkening
    assert np.all(obs.depth[~obs.mask] == 0)
    np.testing.assert_allclose(obs.height_m[obs.mask], 0.008, atol=1e-5)


def test_thickness_is_kept_not_normalised_away():
    thin = observe(*_frame(height_mm=8.0), GEOM)
    thick = observe(*_frame(height_mm=24.0), GEOM)
    assert thick.depth[thick.mask].mean() == pytest.approx(3 * thin.depth[thin.mask].mean(), rel=1e-3)


def test_empty_full_and_holey_frames_are_refused():
    depth, ir = _frame()
    with pytest.raises(ObservationError, match="no cloth"):
        observe(depth, np.zeros_like(ir), GEOM)
    with pytest.raises(ObservationError, match="covers"):
        observe(depth, np.full_like(ir, 200), GEOM)
    holey = depth.copy()
    holey[40:50, 40:60] = np.nan  # half the cloth without a reading
    with pytest.raises(ObservationError, match="no depth reading"):
        observe(holey, ir, GEOM)


def test_a_small_depth_dropout_is_filled_from_the_cloth():
    depth, ir = _frame(square=(20, 20, 100, 100))
    depth[50, 50] = np.nan
    depth[60, 61] = 0.0
    obs = observe(depth, ir, GEOM)
    assert obs.filled == 2
    np.testing.assert_allclose(obs.depth[obs.mask], 0.008 / HEIGHT_RANGE, atol=1e-4)


def test_bad_geometry_is_refused():
    depth, ir = _frame()
    with pytest.raises(ValueError, match="does not fit"):
        observe(depth, ir, ObservationGeometry(crop=(100, 100, 128), distance=0.7))
    with pytest.raises(ValueError):
        ObservationGeometry(crop=(0, 0, 0), distance=0.7)


def test_pixel_mappings_are_inverse_and_reach_the_table(world_factory):
    world = world_factory(0)
    geom = ObservationGeometry.of(world.camera)
    uv = np.array([[200.0, 150.0], [400.5, 333.25]])
    np.testing.assert_allclose(geom.to_camera(geom.to_observation(uv)), uv)
    xy = np.array([31.5, 31.5])
    table = geom.to_table(xy, world.camera)
    np.testing.assert_allclose(table, world.camera.pixel_to_table(geom.to_camera(xy))[:2])
    assert np.all(np.abs(table) < 0.01)  # the observation's centre is the table's


def test_world_and_recording_camera_give_the_same_observation(world_factory):
    """No train/test skew: the 640x480 world and a 320x240 recording of one cloth state agree."""
    from handfold.synthetic import RECORDING_CAMERA
    from handfold.world import Camera, crumpled

    world = world_factory(1)
    world.set_state(crumpled(world, 1))
    small = Camera(RECORDING_CAMERA, world.config.table)
    big = observe_frame(world.render(), world.camera)
    frame = small.render(world.state.positions, world.faces, np.random.default_rng(0), surface_offset=world.sim.radius)
    low = observe_frame(frame, small)
    iou = (big.mask & low.mask).sum() / (big.mask | low.mask).sum()
    both = big.mask & low.mask
    assert iou > 0.93
    assert np.abs(big.depth - low.depth)[both].mean() < 0.02  # < 1 mm of height on average


# ---------------------------------------------------------------- labels
def test_snap_moves_to_the_nearest_pixel_of_the_eroded_mask():
    mask = np.zeros((SIZE, SIZE), bool)
    mask[20:30, 20:30] = True
    p, d = snap_to_mask((10.0, 25.0), mask, erosion=1)
    assert tuple(p) == (21, 25) and d == pytest.approx(11.0)
    p, d = snap_to_mask((24.0, 25.0), mask, erosion=1)
    assert tuple(p) == (24, 25) and d == 0.0
    tiny = np.zeros((SIZE, SIZE), bool)
    tiny[5, 5] = True  # erosion would leave nothing: the mask itself is used
    assert tuple(snap_to_mask((0, 0), tiny)[0]) == (5, 5)


# ---------------------------------------------------------------- augmentation
def _bumped(pick, place):
    """A blob with a sharp bump at the pick and another at the place, to follow cloth points."""
    depth, mask = _blob()
    for (x, y), v in ((pick, 0.9), (place, 0.7)):
        depth[y - 1:y + 2, x - 1:x + 2] = v
    return depth, mask


def _value_at(depth, point):
    x, y = np.rint(point).astype(int)
    return depth[y - 1:y + 2, x - 1:x + 2].max()


PICK, PLACE = (26, 30), (36, 40)


def test_rotation_turns_image_mask_and_actions_together():
    depth, mask = _bumped(PICK, PLACE)
    t = Transform(rotation_deg=90.0)
    d, m = t.apply(depth, mask)
    p, q = t.apply_points(np.array([PICK, PLACE], float))
    # +90 degrees in (x right, y down) pixels turns the image like np.rot90 with k=-1
    np.testing.assert_array_equal(m, np.rot90(mask, k=-1))
    np.testing.assert_allclose(d, np.rot90(depth, k=-1), atol=1e-5)
    assert _value_at(d, p) == pytest.approx(0.9) and _value_at(d, q) == pytest.approx(0.7)


@pytest.mark.parametrize("flip_x, flip_y, expected", [(True, False, np.fliplr), (False, True, np.flipud)])
def test_flips_mirror_image_mask_and_actions(flip_x, flip_y, expected):
    depth, mask = _bumped(PICK, PLACE)
    t = Transform(flip_x=flip_x, flip_y=flip_y)
    d, m = t.apply(depth, mask)
    np.testing.assert_array_equal(m, expected(mask))
    np.testing.assert_allclose(d, expected(depth), atol=1e-6)
    p, q = t.apply_points(np.array([PICK, PLACE], float))
    assert _value_at(d, p) == pytest.approx(0.9) and _value_at(d, q) == pytest.approx(0.7)


@pytest.mark.parametrize("scale", [0.8, 1.2])
def test_scale_changes_the_cloths_size_and_keeps_the_actions_on_it(scale):
    depth, mask = _bumped(PICK, PLACE)
    t = Transform(scale=scale)
    d, m = t.apply(depth, mask)
    assert m.sum() / mask.sum() == pytest.approx(scale**2, rel=0.08)
    assert visible_coverage(m, scale) == pytest.approx(visible_coverage(mask), rel=0.08)  # the state's coverage
    assert visible_coverage(m) == pytest.approx(m.sum() / NOMINAL_CLOTH_PIXELS)
    p, q = t.apply_points(np.array([PICK, PLACE], float))
    centre = (SIZE - 1) / 2
    np.testing.assert_allclose(p, centre + scale * (np.array(PICK) - centre))
    assert _value_at(d, p) > 0.8 and _value_at(d, q) > 0.6  # the bumps moved with their points


@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_depth_scale_changes_the_thickness_only(factor):
    depth, mask = _blob()
    d, m = Transform(depth_scale=factor).apply(depth, mask)
    np.testing.assert_array_equal(m, mask)
    np.testing.assert_allclose(d[mask], factor * depth[mask], rtol=1e-5)
    assert np.all(d[~mask] == 0)


def test_noise_touches_the_cloth_only():
    depth, mask = _blob()
    d, m = Transform(noise_sigma=0.01, noise_seed=3).apply(depth, mask)
    assert np.std(d[mask] - depth[mask]) == pytest.approx(0.01, rel=0.15)
    assert np.all(d[~mask] == 0)
    d2, _ = Transform(noise_sigma=0.01, noise_seed=3).apply(depth, mask)
    np.testing.assert_array_equal(d, d2)  # the noise is part of the draw


def test_every_transform_is_really_drawn():
    """The paper's code never applied scale and depth scale; every range here is sampled."""
    config = AugmentConfig()
    draws = [random_transform(np.random.default_rng(k), config) for k in range(200)]
    for name, (lo, hi) in (("rotation_deg", config.rotation_deg), ("scale", config.scale),
                           ("depth_scale", config.depth_scale)):
        values = np.array([getattr(t, name) for t in draws])
        assert values.min() >= lo and values.max() <= hi
        assert values.std() > 0.2 * (hi - lo)  # spread over the range, not stuck at one value
    assert 0.3 < np.mean([t.flip_x for t in draws]) < 0.7
    assert 0.3 < np.mean([t.flip_y for t in draws]) < 0.7
    assert all(t.noise_sigma == config.depth_noise for t in draws)


def test_augmented_samples_keep_actions_inside_and_on_the_cloth():
    depth, mask = _blob(centre=(52, 50), radius=10)
    pick, place = (58.0, 55.0), (62.0, 61.0)  # near the border: many draws leave the image
    samples, redraws, fallbacks = augment_action(depth, mask, pick, place, np.random.default_rng(0),
                                                 AugmentConfig(factor=30))
    assert len(samples) == 30 and redraws > 0 and fallbacks == 0
    assert samples[0].transform == Transform()  # the original first
    for s in samples:
        assert np.all((s.pick >= 0) & (s.pick <= SIZE - 1)) and np.all((s.place >= 0) & (s.place <= SIZE - 1))
        x, y = np.rint(s.pick).astype(int)
        assert s.mask[y, x]
    assert len({s.transform for s in samples[1:]}) == 29  # every one a fresh draw, none the identity


# ---------------------------------------------------------------- heatmaps
def test_heatmap_is_a_gaussian_with_the_shared_sigma():
    h = gaussian_heatmap((20.0, 30.0))
    assert h.shape == (SIZE, SIZE) and h.dtype == np.float32
    assert h[30, 20] == pytest.approx(1.0)
    assert h[30, 20 + int(HEATMAP_SIGMA)] == pytest.approx(np.exp(-0.5 * (int(HEATMAP_SIGMA) / HEATMAP_SIGMA) ** 2))
    assert np.unravel_index(np.argmax(h), h.shape) == (30, 20)


def test_negative_picks_lie_on_the_mask_away_from_the_pick():
    _, mask = _blob()
    rng = np.random.default_rng(0)
    for _ in range(50):
        x, y = random_negative_pick(mask, rng, avoid=(30, 34), min_distance=4)
        assert mask[int(y), int(x)] and np.hypot(x - 30, y - 34) >= 4


def test_edge_negatives_lie_along_the_outline_and_leave_plain_negatives_as_they_were():
    from handfold.dataset import edge_band

    _, mask = _blob()
    band = edge_band(mask, 2)
    inner = mask & ~band
    assert band.any() and inner.any() and not (band & ~mask).any()
    ys, xs = np.nonzero(band)  # every band pixel is within 2 px of a pixel off the cloth, no inner one is
    off = np.argwhere(~mask)
    near = lambda y, x: np.min(np.max(np.abs(off - (y, x)), axis=1)) <= 2
    assert all(near(y, x) for y, x in zip(ys[::7], xs[::7]))
    assert not any(near(y, x) for y, x in np.argwhere(inner)[::7])
    rng = np.random.default_rng(0)
    picks = [random_negative_pick(mask, rng, avoid=(30, 34), min_distance=4, edge_share=1.0) for _ in range(60)]
    assert all(band[int(y), int(x)] and np.hypot(x - 30, y - 34) >= 4 for x, y in picks)
    mixed = [random_negative_pick(mask, rng, edge_share=0.5) for _ in range(200)]
    share = np.mean([band[int(y), int(x)] for x, y in mixed])
    plain = np.mean([band[int(y), int(x)] for x, y in (random_negative_pick(mask, rng) for _ in range(200))])
    assert share > plain + 0.2  # half from the band, against the band's share of the cloth
    # edge_share 0 draws exactly what the generator drew before edge negatives (values from that code)
    assert random_negative_pick(mask, np.random.default_rng(5), avoid=(30, 34), min_distance=4).tolist() == [27, 38]
    assert [random_negative_pick(mask, np.random.default_rng(s)).tolist() for s in (6, 7)] == [[30, 33], [36, 43]]


def test_edge_negatives_reach_the_dataset_items(tmp_path):
    pytest.importorskip("torch")
    from handfold.dataset import PickPlaceDataset, edge_band

    episodes = Path(__file__).resolve().parents[1] / "data" / "episodes"
    build_dataset([episodes / "episode_000.json", episodes / "episode_001.json"], tmp_path / "ds",
                  DatasetConfig(validation=1, augment=AugmentConfig(factor=3)))
    ds = PickPlaceDataset(tmp_path / "ds", "train", negative_ratio=1.0, seed=0, edge_negatives=1.0)
    assert len(ds) >= 6
    for i in range(len(ds)):
        item = ds[i]
        x, y = item["pick"].numpy().astype(int)
        assert bool(item["negative"]) and edge_band(item["mask"][0].numpy())[y, x]
    with pytest.raises(ValueError, match="edge_negatives"):
        PickPlaceDataset(tmp_path / "ds", "train", edge_negatives=-0.1)


# ---------------------------------------------------------------- building from recordings
@pytest.fixture(scope="module")
def recordings(tmp_path_factory, world_factory):
    """Two tiny 320x240 recordings (frames 0-9 before, 10-19 "hand", 20-29 after one action) and
    their episodes: one good action, one with a frame beyond the video, one far off the cloth."""
    from handfold.recording import CameraInfo, RecordingWriter
    from handfold.synthetic import RECORDING_CAMERA
    from handfold.world import WorldConfig

    root = tmp_path_factory.mktemp("recordings")
    world = world_factory(2, WorldConfig(camera=RECORDING_CAMERA))
    cam = world.camera
    before = world.render(noise=False)
    pick_uv = cam.table_to_pixel(np.array([0.08, 0.08]))
    place_uv = cam.table_to_pixel(np.array([-0.02, -0.02]))
    world.pick_and_place(np.array([0.08, 0.08]), np.array([-0.02, -0.02]))
    after = world.render(noise=False)
    episodes = []
    for name in ("episode_a", "episode_b"):
        folder = root / name
        with RecordingWriter(folder, CameraInfo.from_camera(cam), fps=15) as w:
            for k in range(30):
                f = before if k < 15 else after
                w.add(f.rgb, cam.depth_to_uint16(f.depth), f.ir)
        step = dict(pick=[float(v) for v in pick_uv], place=[float(v) for v in place_uv], grasp_frame=11,
                    release_frame=18, pick_frame=11, place_frame=18, observation_before=8,
                    observation_after=22, before_interval=[0, 10], after_interval=[20, 30], confidence=0.9)
        bad_frames = dict(step, observation_after=999, after_interval=[990, 1000])
        off_cloth = dict(step, pick=[2.0, 2.0])
        data = {"format": "handfold-episode", "version": 1, "recording": str(folder), "image_size": [240, 320],
                "steps": [step, bad_frames, off_cloth], "still_intervals": [[0, 10], [20, 30]], "config": {},
                "warnings": [], "n_frames": 30}
        path = root / f"{name}.json"
        path.write_text(json.dumps(data))
        episodes.append(path)
    return root, episodes


SMALL = DatasetConfig(validation=1, augment=AugmentConfig(factor=4))


def test_label_episode_reports_dropped_actions(recordings):
    _, episodes = recordings
    labels = label_episode(episodes[0], SMALL)
    assert len(labels.actions) == 1 and labels.steps == 3
    reasons = {d["step"]: d["reason"] for d in labels.dropped}
    assert "outside the recording" in reasons[1]
    assert "from the cloth" in reasons[2]
    assert [d["kind"] for d in labels.dropped] == ["bad_observation", "long_pick_snap"]
    a = labels.actions[0]
    assert a.observation.mask[int(a.pick[1]), int(a.pick[0])]
    assert a.after.mask[int(a.place[1]), int(a.place[0])]
    assert a.pick_snap_px <= SMALL.max_snap_px


def test_a_place_read_before_the_hand_was_lost_is_dropped(recordings, tmp_path):
    """A step whose hand MediaPipe lost for longer than the tracker bridges before the pinch opened
    (`place_unseen`) has the carry's point for a place: dropped with its reason; a loss the tracker
    bridges keeps it; an episode of version 1 (no such field) reads as no loss."""
    _, episodes = recordings
    data = json.loads(episodes[0].read_text())
    assert "place_unseen" not in data["steps"][0]
    assert len(label_episode(episodes[0], SMALL).actions) == 1
    kept = []
    for unseen in (SMALL.max_place_unseen, SMALL.max_place_unseen + 4):
        episode = tmp_path / f"unseen_{unseen}.json"
        episode.write_text(json.dumps(dict(data, version=2, steps=[dict(data["steps"][0], place_unseen=unseen)])))
        labels = label_episode(episode, SMALL)
        kept.append(len(labels.actions))
        if not labels.actions:
            assert [d["kind"] for d in labels.dropped] == ["place_unseen"]
            assert f"{unseen} frames" in labels.dropped[0]["reason"]
    assert kept == [1, 0]
    with pytest.raises(ValueError, match="max_place_unseen"):
        DatasetConfig(max_place_unseen=-1)


def test_the_shipped_fold_read_before_the_hand_was_lost_is_the_one_dropped_from_episode_000():
    """episode_000's second fold: MediaPipe lost the hand for 8 frames before it let go, so the
    tracker kept the step with place_unseen 8 and the dataset leaves it out; its other steps stay."""
    shipped = Path(__file__).resolve().parents[1] / "data" / "episodes" / "episode_000.json"
    labels = label_episode(shipped, DatasetConfig())
    assert [(d["step"], d["kind"]) for d in labels.dropped] == [(7, "place_unseen")]
    assert labels.steps == 8 and len(labels.actions) == 7


def test_short_moves_are_dropped_with_a_reason(recordings):
    _, episodes = recordings
    good = label_episode(episodes[0], SMALL).actions[0]
    move = float(np.linalg.norm(good.place_raw - good.pick_raw))
    assert len(label_episode(episodes[0], replace(SMALL, min_move_px=move - 0.5)).actions) == 1
    labels = label_episode(episodes[0], replace(SMALL, min_move_px=move + 0.5))
    assert not labels.actions and "short_move" in [d["kind"] for d in labels.dropped]
    with pytest.raises(ValueError, match="min_move_px"):
        DatasetConfig(min_move_px=-1.0)


def test_build_store_and_load(recordings, tmp_path):
    _, episodes = recordings
    manifest = build_dataset(episodes, tmp_path / "ds", SMALL)
    assert manifest["counts"]["train"] == {"episodes": 1, "actions": 1, "samples": 4}
    assert manifest["counts"]["validation"]["samples"] == 4
    assert manifest["counts"]["dropped_actions"] == 4 and len(manifest["dropped"]) == 4
    assert [e["split"] for e in manifest["episodes"]] == ["train", "validation"]
    assert all(len(e["episode_sha256"]) == 64 for e in manifest["episodes"])
    on_disk = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert on_disk["content_sha256"] == manifest["content_sha256"]
    data = load_dataset(tmp_path / "ds")
    train = data["train"]
    assert train["observation"].shape == (4, SIZE, SIZE) and train["mask"].dtype == bool
    assert data.config == SMALL
    # the stored original is exactly what observe_recording gives: no train/test skew
    from handfold.recording import open_recording

    obs, _ = observe_recording(open_recording(recordings[0] / "episode_a"), 8, (0, 10))
    np.testing.assert_allclose(train["observation"][0], obs.depth, atol=1e-3)
    np.testing.assert_array_equal(train["mask"][0], obs.mask)
    # deterministic given the seed
    again = build_dataset(episodes, tmp_path / "ds2", SMALL)
    assert again["content_sha256"] == manifest["content_sha256"]
    other = build_dataset(episodes, tmp_path / "ds3", DatasetConfig(validation=1, seed=1,
                                                                  augment=AugmentConfig(factor=4)))
    assert other["content_sha256"] != manifest["content_sha256"]


def test_existing_or_foreign_output_is_not_replaced(recordings, tmp_path):
    _, episodes = recordings
    build_dataset(episodes, tmp_path / "ds", SMALL)
    with pytest.raises(DatasetError, match="already exists"):
        build_dataset(episodes, tmp_path / "ds", SMALL)
    build_dataset(episodes, tmp_path / "ds", SMALL, overwrite=True)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "keep.txt").write_text("mine")
    with pytest.raises(DatasetError, match="not a handfold dataset"):
        build_dataset(episodes, tmp_path / "notes", SMALL, overwrite=True)
    assert (tmp_path / "notes" / "keep.txt").exists()


def test_truncated_or_missing_files_fail_on_load(recordings, tmp_path):
    _, episodes = recordings
    build_dataset(episodes, tmp_path / "ds", SMALL)
    npz = tmp_path / "ds" / "train.npz"
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    with pytest.raises(DatasetError, match="truncated"):
        load_dataset(tmp_path / "ds")
    with pytest.raises(DatasetError, match="cannot be read"):
        load_dataset(tmp_path / "ds", verify=False)
    with pytest.raises(DatasetError, match="no manifest"):
        load_dataset(tmp_path)


def test_bad_episode_input_is_a_clear_error(recordings, tmp_path):
    root, episodes = recordings
    data = json.loads(episodes[0].read_text())
    data["recording"] = str(root / "nowhere")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(DatasetError, match="not found"):
        build_dataset([bad], tmp_path / "ds", SMALL)
    with pytest.raises(DatasetError, match="none of the 1"):
        build_dataset(episodes[:1], tmp_path / "ds", SMALL)  # validation=1 of 1 episode
    with pytest.raises(DatasetError, match="does not exist"):
        build_dataset([tmp_path / "missing.json"], tmp_path / "ds", SMALL)


def test_two_recordings_of_one_name_are_refused_by_name(recordings, tmp_path):
    """Two rounds of recordings in different folders but with the same folder names would share an
    episode name (the split and the augmentation stream key on it): refused, naming the clash."""
    root, episodes = recordings
    shutil.copytree(root / "episode_a", tmp_path / "round2" / "episode_a")
    data = json.loads(episodes[0].read_text())
    data["recording"] = str(tmp_path / "round2" / "episode_a")
    twin = tmp_path / "twin.json"
    twin.write_text(json.dumps(data))
    with pytest.raises(DatasetError, match=r"1 recording name\(s\).*episode_a: .*round2"):
        build_dataset([*episodes, twin], tmp_path / "ds", SMALL)
    assert not (tmp_path / "ds").exists()


def test_cli_build_dataset(recordings, tmp_path, capsys):
    from handfold.cli import main

    _, episodes = recordings
    out = tmp_path / "ds"
    assert main(["build-dataset", *map(str, episodes), "--out", str(out), "--validation", "1", "--augment", "2"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["train_samples"] == 2 and summary["dropped_actions"] == 4
    assert main(["build-dataset", str(tmp_path / "none.json"), "--out", str(out)]) == 2


# ---------------------------------------------------------------- torch dataset
def test_importing_the_dataset_does_not_import_torch():
    code = "import sys, handfold.dataset; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_pick_place_dataset_items_negatives_and_workers(recordings, tmp_path):
    torch = pytest.importorskip("torch")
    from handfold.dataset import PickPlaceDataset

    _, episodes = recordings
    build_dataset(episodes, tmp_path / "ds", DatasetConfig(validation=1, augment=AugmentConfig(factor=40)))
    ds = PickPlaceDataset(tmp_path / "ds", "train", negative_ratio=0.5, seed=0)
    assert len(ds) == 40
    item = ds[0]
    assert item["observation"].shape == (1, SIZE, SIZE) and item["pick_map"].shape == (1, SIZE, SIZE)
    negatives = [ds[i] for i in range(len(ds)) if ds.is_negative(i)]
    assert 8 <= len(negatives) <= 32
    for n in negatives:
        assert n["negative"] and float(n["target"].sum()) == 0.0
        x, y = n["pick"].numpy().astype(int)
        assert n["mask"][0, y, x]
    positive = next(ds[i] for i in range(len(ds)) if not ds.is_negative(i))
    peak = np.unravel_index(int(torch.argmax(positive["target"])), (SIZE, SIZE))
    assert np.hypot(peak[1] - positive["place"][0].item(), peak[0] - positive["place"][1].item()) <= 1
    # deterministic, and the same with DataLoader workers as without
    loader = lambda workers: [b["pick"] for b in torch.utils.data.DataLoader(ds, batch_size=8, num_workers=workers)]
    for a, b in zip(loader(0), loader(2)):
        assert torch.equal(a, b)
    ds.set_epoch(1)
    assert [ds.is_negative(i) for i in range(40)] != [PickPlaceDataset(tmp_path / "ds").is_negative(i) for i in range(40)]
    # each item's coverage is its action's state's, whatever scale its augmentation drew
    scales = load_dataset(tmp_path / "ds")["train"]["augmentation"][:, 3]
    original = float(ds[0]["coverage"])
    assert original == pytest.approx((ds.observation[0] > 0).sum() / NOMINAL_CLOTH_PIXELS)
    assert scales.min() < 0.9 and scales.max() > 1.1
    assert all(abs(float(ds[i]["coverage"]) - original) < 0.03 * original for i in range(len(ds)))


def test_visuals_draw_headless():
    import matplotlib

    matplotlib.use("Agg")
    from handfold.dataset.visuals import augmentation_before_after, heatmap_panel, sample_grid

    def shown(ax):  # what an axes shows: its images, and its single-point markers (pick, then place)
        points = [(float(line.get_xdata()[0]), float(line.get_ydata()[0])) for line in ax.get_lines()
                  if len(line.get_xdata()) == 1]
        return [np.asarray(im.get_array()) for im in ax.get_images()], points

    def peak(image):
        y, x = np.unravel_index(np.argmax(image), image.shape)
        return (x, y)

    depth, mask = _blob()
    samples, _, _ = augment_action(depth, mask, (30, 34), (20, 20), np.random.default_rng(0), AugmentConfig(factor=5))
    other = np.flipud(depth)
    fig = sample_grid([depth, other], [mask, np.flipud(mask)], [(30, 34), (10, 12)], [(20, 20), (40, 44)], ["a", "b"])
    for ax, image, points in zip(fig.axes, (depth, other), ([(30, 34), (20, 20)], [(10, 12), (40, 44)])):
        images, markers = shown(ax)
        np.testing.assert_array_equal(images[0], image)
        assert markers == points
    fig = augmentation_before_after(depth, mask, (30, 34), (20, 20), samples[1:])
    np.testing.assert_array_equal(shown(fig.axes[0])[0][0], depth)
    assert shown(fig.axes[0])[1] == [(30, 34), (20, 20)]
    for ax, s in zip(fig.axes[1:], samples[1:]):  # each augmented sample with its own labels
        images, markers = shown(ax)
        np.testing.assert_array_equal(images[0], s.depth)
        np.testing.assert_allclose(markers, [s.pick, s.place])
    assert len([ax for ax in fig.axes if ax.get_images()]) == len(samples)
    fig = heatmap_panel(depth, mask, (30, 34), (20, 20), negative_pick=(25, 30))
    panels = [shown(ax)[0][0] for ax in fig.axes]
    np.testing.assert_array_equal(panels[0], depth)
    assert [peak(panels[k]) for k in (1, 2, 3)] == [(30, 34), (20, 20), (25, 30)]  # pick, place, negative pick
    assert not panels[4].any()  # a negative's target is all zeros


def test_load_or_build_builds_once_then_loads_what_is_there(tmp_path):
    from handfold.dataset import DatasetError, load_or_build_dataset

    episodes = str(Path(__file__).resolve().parents[1] / "data" / "episodes" / "episode_00[01].json")
    config = DatasetConfig(validation=1, augment=AugmentConfig(factor=2))
    built = load_or_build_dataset(tmp_path / "ds", episodes, config, progress=False)
    assert [e["name"] for e in built.manifest["episodes"]] == ["episode_000", "episode_001"]
    stamp = (tmp_path / "ds" / "manifest.json").stat().st_mtime_ns
    again = load_or_build_dataset(tmp_path / "ds", "no/such/*.json", DatasetConfig(), progress=False)
    assert again.manifest["content_sha256"] == built.manifest["content_sha256"]
    assert (tmp_path / "ds" / "manifest.json").stat().st_mtime_ns == stamp
    with pytest.raises(DatasetError, match="no episode files match"):
        load_or_build_dataset(tmp_path / "other", "no/such/*.json", progress=False)
