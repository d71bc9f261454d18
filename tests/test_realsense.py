"""`handfold import-realsense`: real RealSense SDK files in, recording folders out.

Every file here is written by the SDK itself: `handfold.realsense.SoftwareCamera`, a
`pyrealsense2.software_device` laid out like a D400 (a "Stereo Module" sensor with depth z16 and
infrared y8, an "RGB Camera" sensor with colour), is fed the cloth world's renders and recorded by
`pyrealsense2.recorder` into a rosbag2 `.db3`, then imported by `handfold.realsense` and read back
with `handfold.recording.open_recording`. What each test expects it computes itself from what it
fed, never from the package's conversions. `export_recording` (a recording folder written out as
an SDK file) is tested the same way: against the folder's own frames, converted here.

Rigs. The main round trip uses a co-located rig: the three streams share one set of intrinsics and
have identity extrinsics, registered between every pair as a real camera's file has them
(without them `rs.align` would treat the cameras as one, and the importer refuses such a file).
Such depth already sees through the colour camera, so the importer takes it as it is, and the
imported depth is compared exactly with the fed depth, converted to 0.25 mm units by the test
itself. An offset rig (the depth and IR imager 2 cm
beside the colour camera, each rendering the cloth from where it sits) exercises `rs.align`. Its
depth is compared exactly with `rs.align` run on the fed frames without a file, and its IR
re-projection with the colour view's cloth mask.

Colour and infrared go through H.264 (rgb.mp4, ir.mp4), which is lossy: 4:2:0 chroma, and it
smooths the renders' noise. So they are compared in two ways. First, exactly, with what the
writer makes of the fed frames encoded directly: libx264 with one thread is deterministic. Second,
within the codec's measured error of the renders: a mean absolute error under 3.5 levels of 255
for RGB and 2.5 for IR (measured 2.5-2.8 and 1.5-1.6), each frame nearest its own source (so
dropped, repeated or shifted frames fail). Channel order is checked on the red cloth.
"""

from __future__ import annotations

import importlib.util
import json
import sqlite3
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from handfold import realsense
from handfold.realsense import (CONTRACT_DEPTH_SCALE, NearestMatcher, Pinhole, RealSenseError, RealSenseUnavailable,
                                RealSenseWarning, Reprojection, SoftwareCamera, Timed, depth_to_contract_units,
                                export_recording, import_realsense, load_sdk)
from handfold.recording import CameraInfo, RecordingWriter, open_recording
from handfold.world import Camera, ClothWorld, crumpled
from handfold.world.config import CameraConfig, WorldConfig

# pyrealsense2 has wheels for Linux and Windows, none for macOS: there the SDK tests cannot run
if sys.platform == "darwin":
    pytest.skip("pyrealsense2 2.59.1.11053 has no macOS wheel (requirements.txt leaves it out there)",
                allow_module_level=True)
rs = load_sdk()  # elsewhere it is pinned in requirements.txt: a missing SDK fails the tests, loudly

DATA = Path(__file__).parent / "data"
W, H, FPS = 160, 120, 15
CAMERA = CameraConfig(image_width=W, image_height=H, fx=150.0, fy=150.0, cx=79.5, cy=59.5)
INTRINSICS = Pinhole(W, H, CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)
#: colour frame timestamps (ms), unevenly spaced so that timestamps made up from the frame rate fail
TIMES_MS = (5000.0, 5066.6, 5133.4, 5200.1, 5266.5, 5333.3)
#: H.264's mean absolute error on these renders (measured 2.5-2.8 for RGB at crf 20 with 4:2:0 chroma
#: on the red cloth's edges and the renders' noise; 1.5-1.6 for IR at crf 16), with a margin
RGB_MAE, IR_MAE = 3.5, 2.5


@pytest.fixture(scope="module")
def renders():
    """Six camera frames of crumpled cloths (different seeds: every frame differs)."""
    world = ClothWorld(WorldConfig(camera=CAMERA), seed=0)
    frames = []
    for seed in range(len(TIMES_MS)):
        world.set_state(crumpled(world, seed))
        frames.append(world.render(noise=True))
    return frames


def depth_units(frame, scale: float, k: int) -> np.ndarray:
    """The uint16 depth a camera with `scale` metres per unit reports for a render, with a patch
    of missing readings (0) and, for frame 0, a patch read 20 m away (past 0.25 mm uint16)."""
    raw = np.clip(np.rint(frame.depth.astype(np.float64) / scale), 0, 65535).astype(np.uint16)
    raw[5 + k:12 + k, 10:20] = 0
    if k == 0:
        raw[100:104, 140:150] = min(65535, round(20.0 / scale))
    return raw


def _feed(camera: SoftwareCamera, renders, depth_renders, colour: str | None, depth_scale: float | None,
          times_ms) -> dict:
    """Hand the renders to the software camera's sensors, frame by frame (depth, IR, colour, as a
    camera delivers them); returns the images fed, per stream."""
    fed: dict = {}
    for k, (frame, far, t) in enumerate(zip(renders, depth_renders, times_ms)):
        images = {}
        if "depth" in camera.profiles:
            images["depth"] = depth_units(far, depth_scale, k)
        if "infrared" in camera.profiles:
            images["infrared"] = far.ir
        if "color" in camera.profiles:
            images["color"] = np.ascontiguousarray(frame.rgb if colour == "rgb8" else frame.rgb[..., ::-1])
        for name, pixels in images.items():
            fed.setdefault(name, []).append(pixels)
            camera.feed(name, pixels, t, k)
    return fed


def _rig(colour: str | None = "rgb8", depth_scale: float | None = 0.001, infrared: bool = True,
         baseline: float = 0.0) -> SoftwareCamera:
    """A D400-like software camera at the test's intrinsics; the depth and IR imager `baseline`
    metres beside the colour camera (0: all three streams co-located)."""
    return SoftwareCamera(INTRINSICS, colour=colour, depth_scale=depth_scale, infrared=infrared, fps=FPS,
                          baseline=baseline, name="handfold test rig", serial_number="0042")


def record_sdk_file(path: Path, renders, *, colour: str | None = "rgb8", depth_scale: float | None = 0.001,
                    infrared: bool = True, times_ms=TIMES_MS, depth_renders=None, baseline: float = 0.0) -> dict:
    """Record the renders through a software camera into `path` (.db3); returns what was fed per
    stream. `colour` None or `depth_scale` None leaves that stream out; `depth_renders` are what
    the depth and IR imager sees (default: the renders, for a co-located rig)."""
    camera = _rig(colour, depth_scale, infrared, baseline)
    with camera.recording(path):
        return _feed(camera, renders, depth_renders or renders, colour, depth_scale, times_ms)


def sdk_aligned_depth(renders, depth_renders, depth_scale: float, baseline: float) -> list[np.ndarray]:
    """What `rs.align` makes of the depth fed to a rig, straight from a software camera (no file,
    no playback): the reference for the imported depth of an offset rig."""
    camera = _rig("rgb8", depth_scale, False, baseline)
    frames: dict = {"depth": [], "color": []}

    def collect(frame):
        frame.keep()
        frames["depth" if frame.get_profile().stream_type() == rs.stream.depth else "color"].append(frame)

    with camera.streaming(collect):
        fed = _feed(camera, renders, depth_renders, "rgb8", depth_scale, TIMES_MS)
    assert len(frames["depth"]) == len(frames["color"]) == len(renders) and fed
    pair: dict = {}
    block = rs.processing_block(lambda frame, source: source.frame_ready(
        source.allocate_composite_frame([pair["depth"], pair["color"]])))
    composed = rs.frame_queue(2, keep_frames=True)
    block.start(composed)
    align, aligned = rs.align(rs.stream.color), []
    for depth, colour in zip(frames["depth"], frames["color"]):
        pair["depth"], pair["color"] = depth, colour
        block.invoke(depth)
        result = align.process(composed.wait_for_frame(5000).as_frameset())
        aligned.append(np.asanyarray(result.get_depth_frame().get_data()).copy())
    return aligned


def _encoded(path: Path, camera, rgb, ir):
    """Colour and IR frames written by RecordingWriter directly and read back: what the codec makes of them."""
    with RecordingWriter(path, camera, fps=FPS) as writer:
        for colour, infrared in zip(rgb, ir):
            writer.add(colour, np.ones(infrared.shape, np.uint16), infrared)
    return open_recording(path)


def _import(path: Path, out: Path, **kwargs) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("error", RealSenseWarning)  # only the IR-absent test expects one
        return import_realsense(path, out, progress=False, **kwargs)


@pytest.mark.parametrize("colour, scale", [("rgb8", 0.001), ("bgr8", 0.0001)], ids=["rgb8-1mm", "bgr8-0.1mm"])
def test_round_trip(tmp_path, renders, colour, scale):
    """Frames, depth, intrinsics and timestamps come out exactly as fed; colour and IR within
    the codec's error, each frame nearest its own source."""
    sdk_file = tmp_path / "take.db3"
    fed = record_sdk_file(sdk_file, renders, colour=colour, depth_scale=scale)
    source = _import(sdk_file, tmp_path / "rec")
    rec = open_recording(tmp_path / "rec")
    n = len(TIMES_MS)
    assert rec.n_frames == n and len(rec.depth_units) == n and rec.ir is not None and len(rec.ir) == n
    assert source["frames_in_file"] == source["frames_played"] == {"color": n, "depth": n, "infrared": n}

    # depth: the SDK's units (as the file's float32 depth_scale) -> 0.25 mm, rounded and clipped
    file_scale = float(np.float32(scale))
    expected = np.clip(np.rint(np.stack(fed["depth"]).astype(np.float64) * file_scale / 0.00025), 0, 65535)
    assert np.array_equal(rec.depth_units, expected.astype(np.uint16))
    assert np.array_equal(rec.depth_units == 0, np.stack(fed["depth"]) == 0)  # missing stays missing
    assert source["depth_units_m"] == pytest.approx(scale, rel=1e-6)
    assert source["depth_pixels_clipped"] == (40 if scale == 0.001 else 0)  # the 20 m patch, at 1 mm
    assert rec.camera.depth_scale == CONTRACT_DEPTH_SCALE

    # intrinsics of the colour stream
    cam = json.loads((tmp_path / "rec" / "camera.json").read_text())
    assert (cam["width"], cam["height"]) == (W, H)
    assert (cam["fx"], cam["fy"], cam["cx"], cam["cy"]) == (CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)
    valid = expected[0][expected[0] > 0] * 0.00025
    assert cam["distance"] == pytest.approx(np.median(valid), abs=1e-4)

    # timestamps: seconds since the first colour frame, as timestamps.csv writes them (6 decimals)
    assert np.array_equal(rec.timestamps, np.round((np.array(TIMES_MS) - TIMES_MS[0]) / 1000.0, 6))
    assert source["first_timestamp_ms"] == TIMES_MS[0] and source["timestamp_domain"] == "hardware_clock"

    # colour and IR: exactly the frames H.264 makes of what was fed (the writer encoding the renders
    # straight, no SDK between), and within the codec's error of the renders themselves
    reference = _encoded(tmp_path / "reference", rec.camera, [f.rgb for f in renders], [f.ir for f in renders])
    assert np.array_equal(rec.rgb, reference.rgb) and np.array_equal(rec.ir, reference.ir)
    for decoded, sources, limit in ((rec.rgb, [f.rgb for f in renders], RGB_MAE), (rec.ir, [f.ir for f in renders],
                                                                                    IR_MAE)):
        error = np.array([[np.abs(d.astype(np.int16) - s.astype(np.int16)).mean() for s in sources]
                          for d in decoded])
        assert np.all(np.diag(error) < limit), np.diag(error)
        assert np.array_equal(error.argmin(axis=1), np.arange(n))  # each frame nearest its own source
    cloth = renders[0].side == 1  # the red front of the cloth stays red (no channel swap)
    assert rec.rgb[0][cloth][:, 0].mean() > rec.rgb[0][cloth][:, 2].mean() + 80

    meta = json.loads((tmp_path / "rec" / "recording.json").read_text())
    assert meta["frames"] == n and meta["fps"] == FPS and meta["streams"]["ir"] == "ir.mp4"
    assert meta["source"]["file"] == "take.db3" and meta["source"]["device"] == {
        "name": "handfold test rig", "serial_number": "0042"}
    assert meta["source"]["sdk"]["pyrealsense2"] == rs.__version__
    assert meta["source"]["streams"]["color"]["format"] == colour


def test_offset_rig(tmp_path):
    """A depth and IR imager 2 cm beside the colour camera (as on a D435), each seeing the cloth from
    where it is: the depth comes out exactly as `rs.align` makes it of the depth fed (run here on a
    software device, without a file), close to the colour camera's own depth, and the IR is moved
    onto the colour pixels (its cloth mask matches the colour view's, which the IR as recorded does not)."""
    baseline, n = 0.02, 3
    world = ClothWorld(WorldConfig(camera=CAMERA), seed=0)
    imager = Camera(replace(CAMERA, x=baseline), world.config.table)
    renders, seen = [], []
    for seed in range(n):
        world.set_state(crumpled(world, seed))
        renders.append(world.render(noise=True))
        seen.append(imager.render(world.state.positions, world.faces, world.rng, surface_offset=world.sim.radius))
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders, depth_renders=seen, baseline=baseline, times_ms=TIMES_MS[:n])
    source = _import(sdk_file, tmp_path / "rec")
    rec = open_recording(tmp_path / "rec")
    assert source["depth_aligned_to_color"] == "rs.align" and rec.n_frames == n
    file_scale = float(np.float32(0.001))
    iou = lambda a, b: (a & b).sum() / (a | b).sum()
    for k, aligned in enumerate(sdk_aligned_depth(renders, seen, 0.001, baseline)):
        expected = np.clip(np.rint(aligned.astype(np.float64) * file_scale / 0.00025), 0, 65535).astype(np.uint16)
        assert np.array_equal(rec.depth_units[k], expected)
        valid = rec.depth_units[k] > 0
        error = np.abs(rec.depth_units[k] * 0.00025 - renders[k].depth)[valid]
        assert np.mean(error < 0.003) > 0.99 > np.mean(np.abs(seen[k].depth - renders[k].depth) < 0.003)
        cloth = renders[k].ir > 30
        assert iou(rec.ir[k] > 30, cloth) > 0.9 > 0.8 > iou(seen[k].ir > 30, cloth)


def _folder(path: Path, renders, depth_every: int) -> Path:
    """A recording folder of the renders (depth in 0.25 mm units, a patch of missing readings in
    frame 0, depth kept every `depth_every`-th frame, uneven timestamps), as the writer makes one."""
    camera = CameraInfo(width=W, height=H, fx=CAMERA.fx, fy=CAMERA.fy, cx=CAMERA.cx, cy=CAMERA.cy,
                        depth_scale=0.00025, distance=0.7)
    with RecordingWriter(path, camera, fps=FPS, depth_every=depth_every) as writer:
        for k, (frame, t) in enumerate(zip(renders, TIMES_MS)):
            units = np.rint(frame.depth / 0.00025).astype(np.uint16)
            if k == 0:
                units[20:30, 40:60] = 0
                units[0, 0] = 1  # a reading of 0.25 mm: under half of the file's unit, yet no "no reading"
            writer.add(frame.rgb, units, frame.ir, time_s=(t - TIMES_MS[0]) / 1000.0)
    return path


def test_export_a_recording_folder(tmp_path, renders):
    """A folder (depth every 3rd frame) written out as an SDK file and imported again: every colour
    and IR frame, depth at its own rate and timestamps, re-quantised to the file's 1 mm units."""
    folder = open_recording(_folder(tmp_path / "folder", renders, depth_every=3))
    sdk_file = export_recording(tmp_path / "folder", tmp_path / "take.db3")
    assert sdk_file == tmp_path / "take.db3"
    source = _import(sdk_file, tmp_path / "rec")
    rec = open_recording(tmp_path / "rec")
    n = len(renders)
    assert source["frames_in_file"] == source["frames_played"] == {"color": n, "depth": 2, "infrared": n}
    assert {k: v["fps"] for k, v in source["streams"].items()} == {"color": FPS, "depth": FPS // 3, "infrared": FPS}
    assert source["device"]["name"] == "handfold export of folder"
    assert source["depth_units_m"] == pytest.approx(0.001, rel=1e-6) and source["depth_frames_paired"] == 2
    assert np.array_equal(rec.timestamps, folder.timestamps)

    # depth: each colour frame gets the depth frame nearest in time, in 1 mm units (a reading never
    # rounded to "none"), read back at the file's float32 scale into 0.25 mm units
    times = folder.timestamps[folder.depth_frame_index]
    for k in range(n):
        nearest = int(np.argmin(np.abs(times - folder.timestamps[k])))
        original = folder.depth_units[nearest].astype(np.float64)
        millimetres = np.where(original > 0, np.maximum(np.rint(original / 4), 1), 0)
        expected = np.rint(millimetres * float(np.float32(0.001)) / 0.00025).astype(np.uint16)
        assert np.array_equal(rec.depth_units[k], expected), k
        assert np.array_equal(rec.depth_units[k] == 0, original == 0)
        close = original > 2
        assert np.abs(rec.depth_units[k].astype(np.int64) - original)[close].max() <= 2  # half a millimetre
    assert (rec.depth_units[0] == 0).sum() == 200 and (rec.depth_units[2] == 0).sum() == 0
    assert rec.depth_units[0][0, 0] == 4  # 0.25 mm is read 1 mm, not lost

    # colour and IR: the folder's decoded frames, encoded once more
    reference = _encoded(tmp_path / "reference", rec.camera, folder.rgb, folder.ir)
    assert np.array_equal(rec.rgb, reference.rgb) and np.array_equal(rec.ir, reference.ir)

    shorter = export_recording(tmp_path / "folder", tmp_path / "short.db3", max_frames=4, depth_scale=0.0001)
    source = _import(shorter, tmp_path / "short")
    assert source["frames_in_file"] == {"color": 4, "depth": 2, "infrared": 4}
    assert np.array_equal(open_recording(tmp_path / "short").depth_units, folder.depth_units[[0, 0, 1, 1]])
    with pytest.raises(FileExistsError, match="already exists"):
        export_recording(tmp_path / "folder", sdk_file)
    with pytest.raises(ValueError, match=r"\.db3"):
        export_recording(tmp_path / "folder", tmp_path / "take.bag")


def test_a_failed_export_leaves_nothing(tmp_path, renders, monkeypatch):
    _folder(tmp_path / "folder", renders, depth_every=1)
    original = SoftwareCamera.feed
    calls = []

    def failing_feed(self, *args):
        calls.append(1)
        if len(calls) == 7:
            raise OSError("disk full")
        return original(self, *args)

    monkeypatch.setattr(SoftwareCamera, "feed", failing_feed)
    with pytest.raises(OSError, match="disk full"):
        export_recording(tmp_path / "folder", tmp_path / "take.db3")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]


def test_an_older_sdks_bag(tmp_path):
    """A ROS 1 .bag recorded by SDK 2.55.1 (tests/data/make_realsense_bag.py says how; the pinned
    SDK records only .db3) imports with every frame, its depth converted exactly."""
    spec = importlib.util.spec_from_file_location("make_realsense_bag", DATA / "make_realsense_bag.py")
    made = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(made)  # the formulas the file's frames were made by
    source = _import(DATA / "realsense_sdk2.55.bag", tmp_path / "rec")
    rec = open_recording(tmp_path / "rec")
    assert rec.n_frames == made.N and source["frames_in_file"] is None
    assert source["frames_played"] == {"color": made.N, "depth": made.N, "infrared": made.N}
    assert source["device"]["name"] == "handfold test rig (SDK 2.55)"
    fed = [made.frames(k) for k in range(made.N)]
    expected = np.stack([depth for depth, _, _ in fed]).astype(np.float64) * float(np.float32(made.DEPTH_SCALE))
    assert np.array_equal(rec.depth_units, np.rint(expected / 0.00025).astype(np.uint16))
    assert np.array_equal(rec.timestamps, np.round((np.array(made.TIMES_MS) - made.TIMES_MS[0]) / 1000.0, 6))
    assert (rec.camera.fx, rec.camera.cx, rec.camera.width) == (made.FX, made.PPX, made.W)
    for k, (_, ir, rgb) in enumerate(fed):
        assert np.abs(rec.rgb[k].astype(int) - rgb).mean() < 4 and np.abs(rec.ir[k].astype(int) - ir).mean() < 4


def test_the_file_holds_every_frame(tmp_path, renders):
    """The SDK's recorder wrote one image message per frame per stream: what the importer's
    count (and so its dropped-frame check) relies on."""
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders)
    with sqlite3.connect(sdk_file) as db:
        rows = db.execute("SELECT t.name, COUNT(*) FROM messages m JOIN topics t ON m.topic_id = t.id "
                          "WHERE t.name LIKE '%/image/data%' GROUP BY t.name").fetchall()
    assert sorted(count for _, count in rows) == [len(TIMES_MS)] * 3


def test_a_slow_consumer_loses_no_frame(tmp_path, renders, monkeypatch):
    """Playback waits for the encoders (here made slow): every frame of the file arrives."""
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders)
    original = RecordingWriter.add

    def slow_add(self, *args, **kwargs):
        time.sleep(0.05)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(RecordingWriter, "add", slow_add)
    source = _import(sdk_file, tmp_path / "rec")
    assert source["frames_played"] == source["frames_in_file"] == {"color": 6, "depth": 6, "infrared": 6}


def test_dropped_frames_are_an_error(tmp_path, renders, monkeypatch):
    """Should playback ever lose a frame, the count against the file's image messages refuses the
    import (and leaves nothing)."""
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders)
    original = realsense._Playback.__iter__

    def lossy(self):
        for k, frame in enumerate(original(self)):
            if k != 7:
                yield frame

    monkeypatch.setattr(realsense._Playback, "__iter__", lossy)
    with pytest.raises(RealSenseError, match="playback delivered"):
        import_realsense(sdk_file, tmp_path / "rec", progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.db3"]


def test_without_infrared(tmp_path, renders):
    """No IR stream: the recording has no ir.mp4, a warning and recording.json say why."""
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders, infrared=False)
    with pytest.warns(RealSenseWarning, match="no infrared"):
        import_realsense(sdk_file, tmp_path / "rec", progress=False)
    rec = open_recording(tmp_path / "rec")
    assert rec.ir is None and rec.n_frames == len(TIMES_MS)
    assert not (tmp_path / "rec" / "ir.mp4").exists()
    meta = json.loads((tmp_path / "rec" / "recording.json").read_text())
    assert "ir" not in meta["streams"] and meta["source"]["infrared"] is None
    assert any("cloth mask" in note for note in meta["source"]["notes"])


@pytest.mark.parametrize("missing, message", [("depth", "no depth stream"), ("colour", "no colour stream")])
def test_a_missing_stream_is_refused(tmp_path, renders, missing, message):
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders[:2], times_ms=TIMES_MS[:2],
                    **({"depth_scale": None} if missing == "depth" else {"colour": None}))
    with pytest.raises(RealSenseError, match=message) as err:
        import_realsense(sdk_file, tmp_path / "rec", progress=False)
    assert "take.db3" in str(err.value)
    assert not (tmp_path / "rec").exists()


def test_a_file_without_extrinsics_is_refused(tmp_path, renders, monkeypatch):
    """Depth cannot be aligned to colour without the extrinsics between them (rs.align would go on
    as if the two were one camera)."""
    monkeypatch.setattr(rs.stream_profile, "register_extrinsics_to", lambda *args: None)
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders[:2], times_ms=TIMES_MS[:2], infrared=False)
    with pytest.raises(RealSenseError, match="no extrinsics from depth to colour"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RealSenseWarning)
        import_realsense(sdk_file, tmp_path / "rec", progress=False)
    assert not (tmp_path / "rec").exists()


def test_unreadable_files_are_refused(tmp_path, renders):
    garbage = tmp_path / "garbage.db3"
    garbage.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    old = tmp_path / "garbage.bag"
    old.write_bytes(garbage.read_bytes())
    full = tmp_path / "full.db3"
    record_sdk_file(full, renders)
    truncated = tmp_path / "truncated.db3"
    truncated.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    empty = tmp_path / "empty.db3"
    empty.touch()
    cases = {tmp_path / "absent.db3": "does not exist", garbage: "cannot be read", old: "cannot be read",
             truncated: "cannot be read", empty: "empty", tmp_path / "notes.txt": "not a RealSense recording"}
    (tmp_path / "notes.txt").write_text("hello")
    for path, message in cases.items():
        with pytest.raises(RealSenseError, match=message) as err:
            import_realsense(path, tmp_path / "rec", progress=False)
        assert path.name in str(err.value)
        assert not (tmp_path / "rec").exists()


def test_a_stalled_playback_is_an_error(tmp_path, renders, monkeypatch):
    """Playback that stops delivering frames before the end of the file (here: it never resumes
    from the pause the importer starts it in) ends in a clear error within the stall limit, not a
    wait for ever, and leaves nothing at the destination."""
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders)
    monkeypatch.setattr(rs.playback, "resume", lambda self: None)
    monkeypatch.setattr(realsense, "STALL_S", 0.5)
    started = time.monotonic()
    with pytest.raises(RealSenseError, match="no frame for 0.5 s"):
        import_realsense(sdk_file, tmp_path / "rec", progress=False)
    assert time.monotonic() - started < 20 and not (tmp_path / "rec").exists()


def test_a_failure_midway_leaves_nothing(tmp_path, renders, monkeypatch):
    """An error after some frames were written: no folder at the destination, no partial one beside it."""
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders)
    import handfold.recording as recording

    calls = []
    original = recording.RecordingWriter.add

    def failing_add(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise OSError("disk full")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(recording.RecordingWriter, "add", failing_add)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(OSError, match="disk full"):
        import_realsense(sdk_file, out / "rec", progress=False)
    assert list(out.iterdir()) == []


def test_outputs_it_must_not_replace(tmp_path, renders):
    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders[:2], times_ms=TIMES_MS[:2])
    _import(sdk_file, tmp_path / "rec")
    with pytest.raises(FileExistsError, match="already exists"):
        import_realsense(sdk_file, tmp_path / "rec", progress=False)
    _import(sdk_file, tmp_path / "rec", overwrite=True)  # a recording may be replaced
    (tmp_path / "notes").mkdir()
    with pytest.raises(FileExistsError, match="not a handfold recording"):
        import_realsense(sdk_file, tmp_path / "notes", overwrite=True, progress=False)
    with pytest.raises(FileExistsError, match="holds the input"):
        import_realsense(sdk_file, tmp_path, overwrite=True, progress=False)


def test_command_line(tmp_path, renders, capsys):
    from handfold.cli import main

    sdk_file = tmp_path / "take.db3"
    record_sdk_file(sdk_file, renders[:3], times_ms=TIMES_MS[:3])
    assert main(["import-realsense", str(sdk_file), "--out", str(tmp_path / "rec"), "--distance", "0.7"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["frames"] == 3 and summary["infrared"] is True
    assert open_recording(tmp_path / "rec").camera.distance == 0.7
    assert main(["import-realsense", str(sdk_file), "--out", str(tmp_path / "rec")]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["import-realsense", str(tmp_path / "absent.db3"), "--out", str(tmp_path / "x")]) == 2
    assert "absent.db3: does not exist" in capsys.readouterr().err


def test_missing_sdk_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import fails as if it were not installed
    with pytest.raises(RealSenseUnavailable, match=r"pip install 'handfold\[realsense\]'.*libusb-1.0"):
        load_sdk()


def test_missing_libusb_is_named(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def without_libusb(name, *args, **kwargs):  # what importing the wheel gives on a machine without libusb
        if name == "pyrealsense2":
            raise ImportError("libusb-1.0.so.0: cannot open shared object file: No such file or directory")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", without_libusb)
    with pytest.raises(RealSenseUnavailable, match="libusb-1.0-0.*needs libusb-1.0, which is missing"):
        load_sdk()


# ---------------------------------------------------------------------- pure parts, no SDK needed
def test_unit_conversion():
    units = np.array([[0, 1, 2, 65535]], dtype=np.uint16)
    out, clipped = depth_to_contract_units(units, 0.0001)  # 0.1 mm units: x0.4, rounded
    assert out.tolist() == [[0, 0, 1, 26214]] and clipped == 0
    out, clipped = depth_to_contract_units(units, 0.001)  # 1 mm units: x4, clipped at 65535
    assert out.tolist() == [[0, 4, 8, 65535]] and clipped == 1
    with pytest.raises(ValueError):
        depth_to_contract_units(units, 0.0)


def test_nearest_pairing():
    """Colour at 30 fps, depth at 15 fps, one depth frame lost: each colour frame gets the depth
    frame nearest in time, whatever order the file interleaves them in."""
    colour = [Timed(33.3 * k, f"c{k}") for k in range(8)]
    depth = [Timed(66.6 * k + 1.0, f"d{k}") for k in range(4) if k != 2]
    matcher = NearestMatcher(("depth",))
    pairs = []
    for k in range(8):  # depth frames reach the file a little after the colour frames
        pairs += matcher.add_lead(colour[k])
        if k % 2 == 1 and depth and depth[0].time_ms <= colour[k].time_ms + 40:
            pairs += matcher.add("depth", depth.pop(0))
    for d in depth:
        pairs += matcher.add("depth", d)
    pairs += matcher.finish()
    got = [(lead.item, paired["depth"].item) for lead, paired in pairs]
    assert got == [("c0", "d0"), ("c1", "d0"), ("c2", "d1"), ("c3", "d1"), ("c4", "d1"), ("c5", "d3"),
                   ("c6", "d3"), ("c7", "d3")]


def test_reprojection_follows_the_baseline():
    """An IR camera 5 cm to the side of the colour one, a flat table 0.75 m away: the image moves
    by fx * 0.05 / 0.75 = 10 px, and a pixel without depth is placed at the depth it is given."""
    colour = Pinhole(64, 48, 150.0, 150.0, 31.5, 23.5)
    ir = np.zeros((48, 64), np.uint8)
    ir[20:30, 30:40] = 200
    depth = np.full((48, 64), 0.75)
    depth[0, 0] = np.nan
    out = Reprojection(colour, colour, np.eye(3), np.array([0.05, 0.0, 0.0]))(ir, depth, 0.75)
    assert np.array_equal(out[:, :54], ir[:, 10:])
    assert np.array_equal(out[:, 54:], np.zeros((48, 10), np.uint8))  # beyond the IR image
    same = Reprojection(colour, colour, np.eye(3), np.zeros(3))(ir, depth, 0.75)
    assert np.array_equal(same, ir)

