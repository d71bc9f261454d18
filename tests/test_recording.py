"""Recording folders: round trip, atomic writes and clear errors for bad input."""

import json

import numpy as np
import pytest

from handfold.recording import (CameraInfo, RecordingError, RecordingWriter, load_ground_truth, open_recording,
                                open_video, stream_video)
from handfold.world import Camera
from handfold.world.config import CameraConfig

SMALL = CameraConfig(image_width=64, image_height=48, fx=60.0, fy=60.0, cx=31.5, cy=23.5)


def _frames(n, seed=0):
    rng = np.random.default_rng(seed)
    rgb = np.zeros((n, 48, 64, 3), np.uint8)
    for k in range(n):  # a bright square moving over a dark background (compresses realistically)
        rgb[k, 10:30, 5 + k:25 + k] = (200, 60, 40)
    depth = (2800 - rng.integers(0, 40, size=(n, 48, 64))).astype(np.uint16)
    ir = np.where(rgb[..., 0] > 0, 180, 12).astype(np.uint8)
    return rgb, depth, ir


def _write(path, n=12, depth_every=1, gt=None):
    info = CameraInfo.from_camera(Camera(SMALL))
    rgb, depth, ir = _frames(n)
    with RecordingWriter(path, info, fps=15, depth_every=depth_every) as w:
        for k in range(n):
            w.add(rgb[k], depth[k], ir[k])
        w.close(metadata={"kind": "test"}, ground_truth=gt)
    return rgb, depth, ir


def test_round_trip(tmp_path):
    rgb, depth, ir = _write(tmp_path / "rec", gt={"actions": []})
    rec = open_recording(tmp_path / "rec")
    assert rec.n_frames == 12 and rec.rgb.shape == rgb.shape
    assert np.array_equal(rec.depth_units, depth)  # depth is lossless
    assert np.abs(rec.rgb.astype(int) - rgb).mean() < 4  # H.264 is close
    assert np.array_equal(rec.ir > 30, ir > 30)  # the IR mask survives compression
    assert rec.fps == pytest.approx(15, rel=1e-3)
    assert rec.camera == CameraInfo.from_camera(Camera(SMALL))
    d = rec.depth(0)
    assert d.dtype == np.float32 and np.nanmax(np.abs(d - depth[0] * SMALL.depth_scale)) < 1e-6
    assert load_ground_truth(tmp_path / "rec") == {"actions": []}


def test_depth_at_a_lower_rate(tmp_path):
    _, depth, _ = _write(tmp_path / "rec", n=10, depth_every=3)
    rec = open_recording(tmp_path / "rec")
    assert rec.depth_frame_index.tolist() == [0, 3, 6, 9]
    assert np.array_equal(rec.depth_units, depth[::3])
    assert rec.depth_index_near(5) == 2 and rec.depth_index_near(5, within=(0, 5)) == 1
    assert rec.depth_index_near(4, within=(4, 6)) is None


def test_far_depth_is_kept_exactly(tmp_path):
    """Readings past 8.19 m (and jumps as large between frames) do not fit int16 differences: the
    writer keeps such depth as plain uint16 frames."""
    info = CameraInfo.from_camera(Camera(SMALL))
    rgb, depth, ir = _frames(3)
    depth[0, :4, :4], depth[1, :4, :4], depth[2, :4, :4] = 65535, 0, 40000
    with RecordingWriter(tmp_path / "rec", info, fps=15) as w:
        for k in range(3):
            w.add(rgb[k], depth[k], ir[k])
    assert np.array_equal(open_recording(tmp_path / "rec").depth_units, depth)


def test_a_recording_without_ir(tmp_path):
    info = CameraInfo.from_camera(Camera(SMALL))
    rgb, depth, ir = _frames(3)
    with RecordingWriter(tmp_path / "rec", info, fps=15, ir=False) as w:
        with pytest.raises(ValueError, match="no IR stream"):
            w.add(rgb[0], depth[0], ir[0])
        for k in range(3):
            w.add(rgb[k], depth[k], None)
    rec = open_recording(tmp_path / "rec")
    assert rec.ir is None and rec.n_frames == 3 and "ir" not in rec.info["streams"]
    assert not (tmp_path / "rec" / "ir.mp4").exists()
    w = RecordingWriter(tmp_path / "other", info, fps=15)
    with pytest.raises(ValueError, match="ir must be"):
        w.add(rgb[0], depth[0], None)
    w.abort()


def test_existing_output_is_not_overwritten(tmp_path):
    _write(tmp_path / "rec")
    with pytest.raises(FileExistsError):
        _write(tmp_path / "rec")


def test_bad_output_folder(tmp_path):
    with pytest.raises(FileNotFoundError):
        RecordingWriter(tmp_path / "missing" / "rec", CameraInfo.from_camera(Camera(SMALL)), fps=15)


def test_interrupted_write_leaves_nothing(tmp_path):
    info = CameraInfo.from_camera(Camera(SMALL))
    rgb, depth, ir = _frames(5)
    with pytest.raises(KeyboardInterrupt):
        with RecordingWriter(tmp_path / "rec", info, fps=15) as w:
            w.add(rgb[0], depth[0], ir[0])
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_wrong_frame_shape_is_refused(tmp_path):
    info = CameraInfo.from_camera(Camera(SMALL))
    with RecordingWriter(tmp_path / "rec", info, fps=15) as w:
        with pytest.raises(ValueError, match="rgb must be uint8"):
            w.add(np.zeros((10, 10, 3), np.uint8), np.zeros((48, 64), np.uint16), np.zeros((48, 64), np.uint8))
        w.abort()
    assert not (tmp_path / "rec").exists()


def test_missing_camera_json(tmp_path):
    _write(tmp_path / "rec")
    (tmp_path / "rec" / "camera.json").unlink()
    with pytest.raises(RecordingError, match="camera.json"):
        open_recording(tmp_path / "rec")


def test_corrupt_and_empty_video(tmp_path):
    _write(tmp_path / "rec")
    (tmp_path / "rec" / "rgb.mp4").write_bytes(b"not a video at all" * 10)
    with pytest.raises(RecordingError, match="rgb.mp4"):
        open_recording(tmp_path / "rec")
    (tmp_path / "rec" / "rgb.mp4").write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        open_recording(tmp_path / "rec")
    with pytest.raises(RecordingError, match="does not exist"):
        open_video(tmp_path / "nothing.mp4")


def test_streamed_frames_are_the_recordings_and_bad_videos_fail_clearly(tmp_path):
    import itertools
    import threading

    _write(tmp_path / "rec")
    stream = stream_video(tmp_path / "rec")
    assert len(stream) == 12
    assert np.array_equal(np.stack(list(stream)), open_recording(tmp_path / "rec").rgb)
    assert np.array_equal(np.stack(list(stream_video(tmp_path / "rec" / "rgb.mp4"))), np.stack(list(stream)))
    frames = iter(stream)  # stopping early stops the decoding thread
    assert len(list(itertools.islice(frames, 3))) == 3
    frames.close()
    assert not any(t.name.startswith("decode") for t in threading.enumerate())
    meta = tmp_path / "rec" / "recording.json"
    info = json.loads(meta.read_text())
    meta.write_text(json.dumps({**info, "frames": 13}))  # a video shorter than the recording says
    with pytest.raises(RecordingError, match="13"):
        list(stream_video(tmp_path / "rec"))
    assert len(list(itertools.islice(stream_video(tmp_path / "rec"), 5))) == 5  # the first frames are fine
    meta.write_text(json.dumps(info))
    cam = tmp_path / "rec" / "camera.json"
    camera = json.loads(cam.read_text())
    cam.write_text(json.dumps({**camera, "width": 640}))
    with pytest.raises(RecordingError, match="camera.json says 640x48"):
        stream_video(tmp_path / "rec")
    cam.write_text(json.dumps(camera))
    (tmp_path / "rec" / "rgb.mp4").write_bytes(b"not a video at all" * 10)
    with pytest.raises(RecordingError, match="rgb.mp4"):
        list(stream_video(tmp_path / "rec"))
    (tmp_path / "rec" / "rgb.mp4").unlink()  # gone after the stream was made: an error, not a hang
    with pytest.raises(RecordingError, match="rgb.mp4"):
        list(stream)
    (tmp_path / "rec" / "camera.json").unlink()
    with pytest.raises(RecordingError, match="camera.json"):
        stream_video(tmp_path / "rec")


def test_mismatched_stream_lengths(tmp_path):
    _write(tmp_path / "rec")
    ts = tmp_path / "rec" / "timestamps.csv"
    ts.write_text("\n".join(ts.read_text().splitlines()[:-3]) + "\n")
    with pytest.raises(RecordingError, match="disagree"):
        open_recording(tmp_path / "rec")


def test_truncated_depth(tmp_path):
    _write(tmp_path / "rec")
    npz = tmp_path / "rec" / "depth.npz"
    npz.write_bytes(npz.read_bytes()[:200])
    with pytest.raises(RecordingError, match="depth.npz"):
        open_recording(tmp_path / "rec")


def test_camera_json_validation():
    good = CameraInfo.from_camera(Camera(SMALL)).to_dict()
    with pytest.raises(RecordingError, match="lacks"):
        CameraInfo.from_dict({k: v for k, v in good.items() if k != "fx"})
    with pytest.raises(RecordingError, match="finite"):
        CameraInfo.from_dict({**good, "fy": float("nan")})
    assert CameraInfo.from_dict(json.loads(json.dumps(good))) == CameraInfo.from_dict(good)


def test_plain_video(tmp_path):
    _write(tmp_path / "rec")
    video = open_video(tmp_path / "rec" / "rgb.mp4")
    assert video.n_frames == 12 and video.image_size == (48, 64) and video.fps == pytest.approx(15)


def test_depth_agreement_of_a_copy(tmp_path):
    """A copy with depth in other units and at another rate is compared frame by frame at the
    original's depth frames: the largest difference in mm, and whether the holes stayed holes."""
    from dataclasses import replace

    from handfold.recording import depth_agreement

    rgb, depth, ir = _frames(9)
    depth[2, 5:8, 5:8] = 0  # a hole in depth frame 2 (colour frame 2)
    info = CameraInfo.from_camera(Camera(SMALL))
    with RecordingWriter(tmp_path / "original", info, fps=15, depth_every=1) as w:
        for k in range(9):
            w.add(rgb[k], depth[k], ir[k])
        w.close()
    # the copy: 1 mm units (0.25 mm readings rounded: at most 0.5 mm off), every third frame, 7 frames kept
    mm = replace(info, depth_scale=0.001)
    copy_units = np.rint(depth.astype(np.float64) / 4).astype(np.uint16)
    with RecordingWriter(tmp_path / "copy", mm, fps=15, depth_every=3) as w:
        for k in range(7):
            w.add(rgb[k], copy_units[k], ir[k])
        w.close()
    original, copy = open_recording(tmp_path / "original"), open_recording(tmp_path / "copy")
    found = depth_agreement(original, copy)
    nearest = {0: 0, 1: 0, 2: 3, 3: 3, 4: 3, 5: 6, 6: 6}  # the copy's depth frames are colour frames 0, 3, 6
    expected = max(np.abs(copy_units[nearest[k]].astype(float) * 1e-3 - depth[k] * 2.5e-4)[
        (depth[k] > 0) & (copy_units[nearest[k]] > 0)].max() for k in range(7)) * 1000
    assert found["frames"] == 7 and found["max_error_mm"] == pytest.approx(expected, abs=1e-9)
    assert not found["holes_kept"]  # frame 2's hole is compared with frame 3's full copy
    assert depth_agreement(original, original) == {"max_error_mm": 0.0, "holes_kept": True, "frames": 9}
