"""Import what the RealSense SDK recorded into a handfold recording folder (`handfold.recording`).

The RealSense Viewer and `rs.config.enable_record_to_file` write a rosbag2 `.db3` file (SQLite
inside; the SDK pinned here, 2.59.1, records nothing else) or, in older SDKs, a ROS 1 `.bag`, which
the SDK still opens. Either holds every frame of every stream raw or losslessly compressed (PNG),
with the device's intrinsics, extrinsics and depth units. `import_realsense` plays such a file back
through `pyrealsense2` and writes the folder the rest of the course reads:

- colour (rgb8, bgr8, rgba8 or bgra8) -> rgb.mp4, one video frame per colour frame;
- depth (z16) aligned to the colour camera (`rs.align`; a depth stream that already sees through
  the colour camera, same intrinsics and identity extrinsics, is taken as it is), converted from
  the file's depth units (the depth sensor's depth_scale, metres per unit) to the recording
  contract's 0.25 mm units (rounded, clipped to uint16, 0 kept as "no reading") -> depth.npz, the
  depth frame nearest in time to each colour frame;
- infrared (y8), when the file has it, re-projected into the colour camera through the aligned
  depth -> ir.mp4; without it the folder has no ir.mp4, a `RealSenseWarning` says so and
  recording.json notes that the cloth mask (an IR threshold) needs another source;
- camera.json from the colour stream's intrinsics (the depth is aligned to colour), with the
  camera's height over the table taken as the median depth of the first frame unless given;
- timestamps.csv from the colour frames' timestamps (seconds since the first colour frame);
- recording.json's "source": the file, the SDK, the device, the stream profiles, what was paired.

Playback is faithful frame by frame: the file is played with `set_real_time(False)` straight from
its sensors (not through `rs.pipeline`, whose frame syncer hands out framesets that repeat frames
and are not one per colour frame), paused until every sensor has started (otherwise the frames
read before the last sensor starts are lost), and each frame is handed over through a bounded
queue whose blocking put holds the SDK back while the encoders work. For a `.db3`, the frames
played are counted against the image messages in the file, and any shortfall is an error.

Writing goes through `RecordingWriter`: the folder appears complete or not at all.

The other way round, `export_recording` writes a recording folder as the SDK file a camera would
have recorded of the same scene, through `SoftwareCamera` (a `pyrealsense2.software_device`
recorded by `pyrealsense2.recorder`): the import path can be tried without a camera (notebook 01's
last section), and the tests make real SDK files with it.

`pyrealsense2` is imported here only, when a file is imported (`pip install 'handfold[realsense]'`;
on Linux its wheel needs the system's libusb-1.0).
"""

from __future__ import annotations

import json
import math
import os
import queue
import shutil
import sqlite3
import struct
import tempfile
import threading
import time
import warnings
from collections import deque
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import cv2
import numpy as np

from .recording import FORMAT, CameraInfo, RecordingError, RecordingWriter, put_until, open_recording

#: Metres per depth unit of a recording folder (docs/design.md section 1): an L515's 0.25 mm.
CONTRACT_DEPTH_SCALE = 0.00025
#: The files the SDK plays back, by suffix.
SUFFIXES = {".db3": "rosbag2 (SQLite), as the SDK records now",
            ".bag": "ROS 1 bag, as earlier SDK versions recorded"}
#: What to do when pyrealsense2 is missing or cannot load.
INSTALL_HINT = ("reading RealSense recordings needs pyrealsense2: pip install 'handfold[realsense]'; on Linux its "
                "wheel also needs the system's libusb-1.0 (Debian/Ubuntu: apt-get install libusb-1.0-0)")
#: The colour formats read (`_rgb` turns each into RGB).
COLOUR_FORMATS = ("rgb8", "bgr8", "rgba8", "bgra8")
#: Frames of a stream held while waiting for the colour frame they are nearest to (a bound on
#: memory if one stream runs on after the colour stream ends).
MAX_BUFFERED = 32
#: Frames played ahead of the encoders.
AHEAD = 8
#: Seconds without a frame, the file not yet at its end, after which playback is taken to have
#: stalled (an SDK read error on its own thread ends no stream otherwise).
STALL_S = 30.0


class RealSenseError(RecordingError):
    """A RealSense file that cannot be imported; the message names the file and what is wrong."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        super().__init__(f"{self.path}: {problem}")


class RealSenseUnavailable(RuntimeError):
    """pyrealsense2 is not installed, or its native library cannot load (libusb-1.0 missing)."""


class RealSenseWarning(UserWarning):
    """Something about an imported file the user should know (no infrared stream, say)."""


def load_sdk() -> Any:
    """The `pyrealsense2` module, or RealSenseUnavailable saying what to install."""
    try:
        import pyrealsense2
    except ImportError as err:
        detail = str(err)
        why = "its native library needs libusb-1.0, which is missing" if "libusb" in detail else detail
        raise RealSenseUnavailable(f"{INSTALL_HINT} ({why})") from err
    return pyrealsense2


# ---------------------------------------------------------------------- pairing
@dataclass
class Timed:
    """A frame of one stream with its timestamp (milliseconds, the SDK's unit)."""

    time_ms: float
    item: Any


class NearestMatcher:
    """Pairs each frame of a leading stream with the frame nearest in time of each other stream.

    Frames are added in the order a file plays them, each stream in increasing time. A leading
    frame is paired once every other stream has a frame at or after its time (or has ended), so
    the nearest one is known; of two equally near, the earlier is taken. A frame may be paired
    with several leading frames (a depth stream slower than the colour one). Pure Python, so that
    the pairing is tested without the SDK.
    """

    def __init__(self, others: tuple[str, ...]) -> None:
        self.others = others
        self._leads: deque[Timed] = deque()
        self._buffers: dict[str, list[Timed]] = {name: [] for name in others}
        self._ended = False

    def add_lead(self, frame: Timed) -> list[tuple[Timed, dict[str, Timed | None]]]:
        """Add a leading frame; returns the pairs that are now complete, in order."""
        self._leads.append(frame)
        return self._ready()

    def add(self, stream: str, frame: Timed) -> list[tuple[Timed, dict[str, Timed | None]]]:
        """Add a frame of another stream; returns the pairs that are now complete, in order."""
        buffer = self._buffers[stream]
        buffer.append(frame)
        if not self._leads and len(buffer) > MAX_BUFFERED:
            del buffer[0]
        return self._ready()

    def finish(self) -> list[tuple[Timed, dict[str, Timed | None]]]:
        """Every stream has ended: pair the leading frames still waiting (None where a stream had
        no frame at all)."""
        self._ended = True
        return self._ready()

    def _ready(self) -> list[tuple[Timed, dict[str, Timed | None]]]:
        done = []
        while self._leads:
            lead = self._leads[0]
            if not self._ended and any(not b or b[-1].time_ms < lead.time_ms for b in self._buffers.values()):
                break
            self._leads.popleft()
            done.append((lead, {name: self._nearest(name, lead.time_ms) for name in self.others}))
        return done

    def _nearest(self, stream: str, t: float) -> Timed | None:
        """The frame of `stream` nearest `t`; the ones before it are dropped (later leading
        frames are later in time, so none of them can be nearer to those)."""
        buffer = self._buffers[stream]
        if not buffer:
            return None
        after = next((k for k, f in enumerate(buffer) if f.time_ms >= t), len(buffer))
        if after == len(buffer):
            best = after - 1
        elif after == 0:
            best = 0
        else:
            best = after - 1 if t - buffer[after - 1].time_ms <= buffer[after].time_ms - t else after
        del buffer[:best]
        return buffer[0]


# ---------------------------------------------------------------------- geometry
def depth_to_contract_units(units: np.ndarray, depth_scale: float) -> tuple[np.ndarray, int]:
    """uint16 depth in units of `depth_scale` metres -> uint16 in CONTRACT_DEPTH_SCALE (0.25 mm)
    units, rounded to the nearest unit and clipped to 65535 (16.4 m); 0 ("no reading") stays 0.
    Also returns how many pixels were clipped."""
    return _convert_depth(units, depth_scale, CONTRACT_DEPTH_SCALE, keep_readings=False)


def _convert_depth(units: np.ndarray, from_scale: float, to_scale: float,
                   keep_readings: bool) -> tuple[np.ndarray, int]:
    """uint16 depth from units of `from_scale` to units of `to_scale` metres, rounded and clipped to
    65535, 0 kept as "no reading"; with `keep_readings` a reading never rounds down to 0. Also
    returns how many pixels were clipped."""
    for scale in (from_scale, to_scale):
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"depth_scale must be a positive number of metres per unit, got {scale!r}")
    converted = np.rint(units.astype(np.float64) * (float(from_scale) / float(to_scale)))
    if keep_readings:
        converted = np.where(units > 0, np.maximum(converted, 1), 0)
    clipped = int(np.count_nonzero(converted > 65535))
    return np.clip(converted, 0, 65535).astype(np.uint16), clipped


@dataclass(frozen=True)
class Pinhole:
    """Intrinsics of one stream in pixels (distortion is not modelled)."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float


class Reprojection:
    """Resamples images of another camera (the infrared) onto the colour camera's pixels.

    `rotation` (3, 3) and `translation` (3,) take a point in the colour camera's frame to the other
    camera's (p_other = R p_colour + t, metres). For each frame, every colour pixel is lifted to
    its 3-D point by the depth aligned to the colour camera, moved into the other camera and
    projected there; the image is sampled bilinearly there, 0 outside it. Pixels without depth are
    lifted to `fill_m` (the camera's height over the table, for an overhead camera). Lens
    distortion is ignored (the pinhole model of the rest of the course). The colour pixels' rays
    are computed once, in float32 (a thousandth of a pixel at 640 x 480).
    """

    def __init__(self, colour: Pinhole, source: Pinhole, rotation: np.ndarray, translation: np.ndarray) -> None:
        self.colour, self.source = colour, source
        self.rotation = np.asarray(rotation, dtype=np.float64)
        self.translation = np.asarray(translation, dtype=np.float64)
        v, u = np.mgrid[0:colour.height, 0:colour.width].astype(np.float64)
        rays = np.stack([(u - colour.ppx) / colour.fx, (v - colour.ppy) / colour.fy, np.ones_like(u)], axis=-1)
        turned = rays @ self.rotation.T  # the rays in the other camera's axes
        self._rays = [np.ascontiguousarray(turned[..., k], dtype=np.float32) for k in range(3)]

    def __call__(self, image: np.ndarray, depth_m: np.ndarray, fill_m: float) -> np.ndarray:
        """`image` (the other camera's) on the colour pixels, given `depth_m` (H, W) aligned to the
        colour camera in metres (NaN or 0 where there is no reading)."""
        h, w = self.colour.height, self.colour.width
        if depth_m.shape != (h, w):
            raise ValueError(f"depth must be {(h, w)} like the colour image, got {depth_m.shape}")
        z = np.asarray(depth_m, dtype=np.float32)
        z = np.where(np.isfinite(z) & (z > 0), z, np.float32(fill_m))
        tx, ty, tz = (np.float32(c) for c in self.translation)
        x, y, depth = (ray * z + t for ray, t in zip(self._rays, (tx, ty, tz)))
        ahead = depth > 1e-6
        inverse = np.divide(1.0, depth, out=np.zeros_like(depth), where=ahead)
        map_x = np.where(ahead, x * inverse * np.float32(self.source.fx) + np.float32(self.source.ppx), -1e6)
        map_y = np.where(ahead, y * inverse * np.float32(self.source.fy) + np.float32(self.source.ppy), -1e6)
        return cv2.remap(image, map_x.astype(np.float32), map_y.astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _is_identity(rotation: np.ndarray, translation: np.ndarray) -> bool:
    return bool(np.allclose(rotation, np.eye(3), atol=1e-9) and np.allclose(translation, 0.0, atol=1e-9))


def _same_camera(profile: Any, colour: Any) -> bool:
    """Whether a stream sees through the colour camera itself: the same intrinsics (distortion
    included) and identity extrinsics. Its images need no alignment (and `rs.align` would not
    leave them as they are: it projects each depth pixel's corners, and rounding at the pixel
    borders moves a few per cent of the readings by a pixel)."""
    a = profile.as_video_stream_profile().get_intrinsics()
    b = colour.as_video_stream_profile().get_intrinsics()
    same = ((a.width, a.height, a.fx, a.fy, a.ppx, a.ppy, a.model, list(a.coeffs))
            == (b.width, b.height, b.fx, b.fy, b.ppx, b.ppy, b.model, list(b.coeffs)))
    try:
        return same and _is_identity(*_extrinsics(colour, profile))
    except RuntimeError:  # no extrinsics in the file
        return False


# ---------------------------------------------------------------------- the file
def _stream_name(rs: Any, stream: Any) -> str:
    return {rs.stream.color: "color", rs.stream.depth: "depth", rs.stream.infrared: "infrared"}.get(
        stream, str(stream).split(".")[-1])


def _profile_dict(rs: Any, profile: Any) -> dict:
    """A video stream profile as JSON: stream, format, size, rate and intrinsics."""
    video = profile.as_video_stream_profile()
    intr = video.get_intrinsics()
    return {"stream": _stream_name(rs, profile.stream_type()), "index": profile.stream_index(),
            "format": str(profile.format()).split(".")[-1], "width": intr.width, "height": intr.height,
            "fps": profile.fps(), "intrinsics": {"fx": intr.fx, "fy": intr.fy, "ppx": intr.ppx, "ppy": intr.ppy,
                                                 "model": str(intr.model).split(".")[-1],
                                                 "coeffs": [float(c) for c in intr.coeffs]}}


def _pinhole(profile: Any) -> Pinhole:
    intr = profile.as_video_stream_profile().get_intrinsics()
    return Pinhole(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)


def _extrinsics(profile_from: Any, profile_to: Any) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with p_to = R p_from + t; the SDK stores R column-major."""
    ext = profile_from.get_extrinsics_to(profile_to)
    return np.asarray(ext.rotation, dtype=np.float64).reshape(3, 3).T, np.asarray(ext.translation, dtype=np.float64)


def _device_info(rs: Any, device: Any) -> dict:
    """What the file says about the camera (name, serial number, firmware, ...), as recorded."""
    info = {}
    for key in ("name", "serial_number", "firmware_version", "product_line", "product_id", "usb_type_descriptor"):
        field = getattr(rs.camera_info, key, None)
        if field is not None and device.supports(field):
            info[key] = device.get_info(field)
    return info


_TOPIC_NAMES = {"color": "Color", "depth": "Depth", "infrared": "Infrared"}


def _db3_contents(path: Path, streams: dict[str, int]) -> tuple[dict[str, int], int | None]:
    """For a rosbag2 file: the image messages of each stream (name -> stream index) in it, and the
    file format version the SDK recorded; read with SQLite, independently of the playback."""
    try:
        with closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as db:
            counts = {}
            for name, index in streams.items():
                pattern = f"/device_0/sensor_%/{_TOPIC_NAMES[name]}_{index}/image/data%"
                counts[name] = db.execute("SELECT COUNT(*) FROM messages m JOIN topics t ON m.topic_id = t.id "
                                          "WHERE t.name LIKE ?", (pattern,)).fetchone()[0]
            row = db.execute("SELECT m.data FROM messages m JOIN topics t ON m.topic_id = t.id "
                             "WHERE t.name = '/file_version' LIMIT 1").fetchone()
    except sqlite3.Error as err:
        raise RealSenseError(path, f"cannot be read as a rosbag2 (.db3) file: {err} (truncated or corrupt?)") from err
    version = None
    if row is not None and len(row[0]) >= 8 and row[0][1] == 1:  # CDR little-endian UInt32
        version = struct.unpack("<I", row[0][4:8])[0]
    return counts, version


def _check_input(path: Path) -> None:
    if not path.exists():
        raise RealSenseError(path, "does not exist")
    if not path.is_file():
        raise RealSenseError(path, "is not a file (a RealSense recording is one .db3 or .bag file)")
    if path.suffix.lower() not in SUFFIXES:
        raise RealSenseError(path, f"is not a RealSense recording: the SDK plays back {sorted(SUFFIXES)} files")
    try:
        with open(path, "rb") as f:
            if not f.read(1):
                raise RealSenseError(path, "is empty (0 bytes)")
    except OSError as err:
        raise RealSenseError(path, f"cannot be read: {err.strerror}") from err


def _check_output(out: Path, source: Path, overwrite: bool) -> None:
    """Refuse, before any work, an output that exists (without `overwrite`), that is not a
    handfold recording (`overwrite` replaces recordings only), or that holds the input file."""
    if out.resolve() in source.resolve().parents:
        raise FileExistsError(f"the output {out} holds the input {source}; replacing it would destroy it")
    if not out.exists():
        return
    if not overwrite:
        raise FileExistsError(f"{out} already exists; pass overwrite=True (or --overwrite) to replace it")
    try:
        meta = json.loads((out / "recording.json").read_text()) if out.is_dir() else None
    except (OSError, ValueError):
        meta = None
    if not (isinstance(meta, dict) and meta.get("format") == FORMAT):
        raise FileExistsError(f"{out} exists and is not a handfold recording; refusing to replace it "
                              "(delete it or choose another output)")


class _Playback:
    """Every frame of the chosen streams of a file, in the order the file holds them.

    The SDK's playback runs on its own threads; its frame callback puts each frame into a
    bounded queue and waits while the queue is full, so the playback never runs further ahead
    of the consumer than `ahead` frames and never drops one. Iterate once.
    """

    def __init__(self, rs: Any, device: Any, profiles: list[Any], path: Path, ahead: int = AHEAD,
                 stall_s: float | None = None) -> None:
        self.rs = rs
        self.path = path
        self.stall_s = STALL_S if stall_s is None else stall_s
        self.device = device
        self.playback = device.as_playback()
        self.profiles = profiles
        self.ahead = ahead

    def __iter__(self) -> Iterator[Any]:
        rs, playback = self.rs, self.playback
        frames: queue.Queue = queue.Queue(maxsize=self.ahead)
        ended = threading.Event()
        abandon = threading.Event()

        def on_status(status: Any) -> None:
            if status == rs.playback_status.stopped:
                ended.set()

        def on_frame(frame: Any) -> None:  # on the SDK's thread
            frame.keep()
            put_until(frames, frame, abandon)

        by_sensor: dict[int, tuple[Any, list[Any]]] = {}
        sensors = self.device.query_sensors()
        for profile in self.profiles:
            for k, sensor in enumerate(sensors):
                if any(p.unique_id() == profile.unique_id() for p in sensor.get_stream_profiles()):
                    by_sensor.setdefault(k, (sensor, []))[1].append(profile)
        playback.set_real_time(False)  # as fast as the consumer takes frames, not the recorded pace
        playback.set_status_changed_callback(on_status)
        playback.pause()  # no frame is read until every sensor listens
        opened: list[Any] = []
        closer: threading.Thread | None = None
        try:
            for sensor, wanted in by_sensor.values():
                sensor.open(wanted)
                opened.append(sensor)
                sensor.start(on_frame)
            playback.resume()
            last = time.monotonic()
            while True:
                try:
                    yield frames.get(timeout=0.05)
                    last = time.monotonic()
                    continue
                except queue.Empty:
                    pass
                if not ended.is_set() and time.monotonic() - last > self.stall_s:
                    raise RealSenseError(self.path, f"playback delivered no frame for {self.stall_s:g} s before "
                                                    "the end of the file (a damaged file?)")
                if ended.is_set() and closer is None:
                    # the last frames may still be on their way: closing the sensors waits for them
                    closer = threading.Thread(target=self._close, args=(opened,), daemon=True)
                    closer.start()
                if closer is not None and not closer.is_alive() and frames.empty():
                    break
        finally:
            abandon.set()  # a consumer that stopped early: the callbacks waiting on the queue return
            if closer is None:
                self._close(opened)
            else:
                closer.join()
            while not frames.empty():
                frames.get_nowait()

    @staticmethod
    def _close(sensors: list[Any]) -> None:
        for sensor in sensors:
            try:
                sensor.stop()
            except RuntimeError:  # already stopped by the end of the file
                pass
            sensor.close()


def _rgb(rs: Any, frame: Any, fmt: Any) -> np.ndarray:
    data = np.asanyarray(frame.get_data())
    if fmt == rs.format.rgb8:
        return np.ascontiguousarray(data)
    if fmt == rs.format.bgr8:
        return np.ascontiguousarray(data[..., ::-1])
    if fmt == rs.format.rgba8:
        return np.ascontiguousarray(data[..., :3])
    return np.ascontiguousarray(data[..., 2::-1])  # bgra8


def _choose(rs: Any, path: Path, device: Any) -> tuple[Any, Any, Any | None, list[str]]:
    """The colour, depth and infrared (or None) profiles to import, and notes on the choice."""
    profiles = [p for sensor in device.query_sensors() for p in sensor.get_stream_profiles()]
    video = [p for p in profiles if p.is_video_stream_profile()]
    present = sorted({f"{_stream_name(rs, p.stream_type())} ({str(p.format()).split('.')[-1]})" for p in video})
    listed = ", ".join(present) or "none"
    notes: list[str] = []
    colour = sorted((p for p in video if p.stream_type() == rs.stream.color), key=lambda p: p.stream_index())
    if not colour:
        raise RealSenseError(path, f"has no colour stream (video streams in the file: {listed}); "
                                   "tracking the hand needs one")
    readable = [p for p in colour if str(p.format()).split(".")[-1] in COLOUR_FORMATS]
    if not readable:
        raise RealSenseError(path, f"its colour stream is {str(colour[0].format()).split('.')[-1]}; the importer "
                                   f"reads {', '.join(COLOUR_FORMATS)} (record colour as rgb8)")
    depth = sorted((p for p in video if p.stream_type() == rs.stream.depth), key=lambda p: p.stream_index())
    if not depth:
        raise RealSenseError(path, f"has no depth stream (video streams in the file: {listed}); "
                                   "the observations are depth images")
    if depth[0].format() != rs.format.z16:
        raise RealSenseError(path, f"its depth stream is {str(depth[0].format()).split('.')[-1]}, not z16")
    infrared = [p for p in video if p.stream_type() == rs.stream.infrared]
    ir = [p for p in infrared if p.format() == rs.format.y8]
    ir.sort(key=lambda p: (p.stream_index() != 1, p.stream_index()))  # the left imager: the depth's viewpoint
    if infrared and not ir:
        notes.append(f"the infrared stream is {str(infrared[0].format()).split('.')[-1]}, not y8: not imported")
    return readable[0], depth[0], (ir[0] if ir else None), notes


def import_realsense(path: str | Path, out: str | Path, overwrite: bool = False, progress: bool = True,
                     distance: float | None = None, table_size: float | None = None) -> dict:
    """Import a RealSense SDK recording (`.db3`, or `.bag`) as the recording folder `out`.

    `distance` is the camera's height over the table in metres (default: the median depth of the
    first frame); `table_size` the side of the workspace table (default camera.json's, 0.40 m).
    `overwrite` replaces an existing recording folder (never another folder). Returns what went
    into recording.json's "source", with "out" added. Raises RealSenseError (a RecordingError)
    for a file that is missing, unreadable, or lacks a colour or depth stream,
    RealSenseUnavailable without pyrealsense2, FileExistsError for an output it must not replace;
    nothing is left at `out` when it fails.
    """
    path, out = Path(path), Path(out)
    _check_input(path)
    _check_output(out, path, overwrite)
    if distance is not None and not (math.isfinite(distance) and distance > 0):
        raise ValueError(f"distance must be a positive number of metres, got {distance!r}")
    if table_size is not None and not (math.isfinite(table_size) and table_size > 0):
        raise ValueError(f"table_size must be a positive number of metres, got {table_size!r}")
    rs = load_sdk()
    try:
        device = rs.context().load_device(str(path))
    except RuntimeError as err:
        raise RealSenseError(path, f"cannot be read as a RealSense recording ({SUFFIXES[path.suffix.lower()]}): "
                                   f"{err}") from err
    job = _Import(rs, path, device, distance, table_size)
    job.run(out, overwrite, progress)
    return {**job.source, "out": str(out)}


class _Import:
    """One file's import: the streams chosen and described, then each colour frame with the depth
    and infrared frames nearest it written out; the writer is made at the first frame, whose
    depth gives the camera's height when it is not given."""

    def __init__(self, rs: Any, path: Path, device: Any, distance: float | None, table_size: float | None) -> None:
        self.rs, self.path, self.device = rs, path, device
        self.distance, self.table_size = distance, table_size
        self.colour, self.depth, self.ir, self.notes = _choose(rs, path, device)
        self.chosen = {"color": self.colour, "depth": self.depth}
        if self.ir is not None:
            self.chosen["infrared"] = self.ir
        self.in_file: dict[str, int] | None = None
        file_version = None
        if path.suffix.lower() == ".db3":
            self.in_file, file_version = _db3_contents(path, {k: p.stream_index() for k, p in self.chosen.items()})
            for name in ("color", "depth"):
                if self.in_file[name] == 0:
                    raise RealSenseError(path, f"its {'colour' if name == 'color' else name} stream holds no frames")
        else:
            self.notes.append("a .bag file: the frames played back are not counted against the file")
        try:
            self.depth_scale = float(device.first_depth_sensor().get_depth_scale())
        except RuntimeError:
            self.depth_scale = 0.0  # a depth sensor without depth units: the frames carry them
        if self.ir is None:
            note = ("the file has no infrared (y8) stream: no ir.mp4 is written, and the cloth mask (an IR threshold) "
                    "needs another source before build-dataset can use this recording")
            warnings.warn(f"{path}: {note}", RealSenseWarning, stacklevel=3)
            self.notes.append(note)
        self.pinhole = _pinhole(self.colour)
        self.reproject: Reprojection | None = None
        ir_same_camera = self.ir is not None and _same_camera(self.ir, self.colour)
        if self.ir is not None and not ir_same_camera:
            try:
                rotation, translation = _extrinsics(self.colour, self.ir)
            except RuntimeError as err:
                raise RealSenseError(path, f"has no extrinsics from colour to infrared: {err}") from err
            self.reproject = Reprojection(self.pinhole, _pinhole(self.ir), rotation, translation)
        try:
            _extrinsics(self.depth, self.colour)
        except RuntimeError as err:  # rs.align would go on as if the two cameras were one
            raise RealSenseError(path, f"has no extrinsics from depth to colour, so the depth cannot be aligned "
                                       f"to the colour camera: {err}") from err
        self.depth_same_camera = _same_camera(self.depth, self.colour)
        self.fps = float(self.colour.fps())
        if self.fps <= 0:
            self.fps = 30.0
            self.notes.append("the colour stream states no frame rate: 30 fps assumed for the videos")
        self.source: dict = {
            "kind": "realsense", "file": path.name, "file_bytes": path.stat().st_size,
            "file_format": SUFFIXES[path.suffix.lower()], "file_format_version": file_version,
            "sdk": {"pyrealsense2": getattr(rs, "__version__", "unknown")},
            "device": _device_info(rs, device),
            "streams": {name: _profile_dict(rs, p) for name, p in self.chosen.items()},
            "depth_units_m": self.depth_scale, "depth_converted_to_m": CONTRACT_DEPTH_SCALE,
            "depth_aligned_to_color": ("rs.align" if not self.depth_same_camera else
                                       "not needed: the depth stream has the colour stream's intrinsics and "
                                       "identity extrinsics"),
            "infrared": (None if self.ir is None else
                         "the colour camera's own viewpoint (no re-projection)" if ir_same_camera else
                         "re-projected into the colour camera through the aligned depth"),
            "frames_in_file": self.in_file,
        }
        self.writer: RecordingWriter | None = None
        self.t0: float | None = None
        self.last: float | None = None
        self.domain: str | None = None
        self.clipped = 0
        self.offsets: list[float] = []
        self.depth_used: set[int] = set()
        self._pair: dict[str, Any] = {}
        self._composer = rs.processing_block(self._compose)
        self._composed = rs.frame_queue(2, keep_frames=True)
        self._composer.start(self._composed)
        self._align = rs.align(rs.stream.color)

    def _compose(self, frame: Any, source: Any) -> None:
        """A processing block's work: a frameset of the depth and colour frames paired, for rs.align."""
        source.frame_ready(source.allocate_composite_frame([self._pair["depth"], self._pair["color"]]))

    def _aligned_depth(self, depth: Any, colour: Any) -> np.ndarray:
        """The depth frame's readings (its own units) on the colour camera's pixels."""
        if self.depth_same_camera:
            return np.asanyarray(depth.get_data())
        self._pair["depth"], self._pair["color"] = depth, colour
        self._composer.invoke(depth)
        try:
            frameset = self._composed.wait_for_frame(5000).as_frameset()
            return np.asanyarray(self._align.process(frameset).get_depth_frame().get_data())
        except RuntimeError as err:
            raise RealSenseError(self.path, f"cannot align depth to colour: {err}") from err

    def run(self, out: Path, overwrite: bool, progress: bool) -> None:
        """Play the file and write the folder; on any failure nothing is left at `out`."""
        from tqdm import tqdm

        matcher = NearestMatcher(("depth", "infrared") if self.ir is not None else ("depth",))
        ids = {p.unique_id(): name for name, p in self.chosen.items()}
        counts = {name: 0 for name in self.chosen}
        total = self.in_file["color"] if self.in_file else None
        try:
            with tqdm(total=total, desc=f"import {self.path.name}", unit="frame", disable=not progress) as bar:
                for frame in _Playback(self.rs, self.device, list(self.chosen.values()), self.path):
                    name = ids.get(frame.get_profile().unique_id())
                    if name is None:
                        continue
                    counts[name] += 1
                    timed = Timed(float(frame.get_timestamp()), frame)
                    for lead, paired in matcher.add_lead(timed) if name == "color" else matcher.add(name, timed):
                        self._write(lead, paired, out, overwrite)
                        bar.update(1)
                for lead, paired in matcher.finish():
                    self._write(lead, paired, out, overwrite)
                    bar.update(1)
            if self.in_file is not None and counts != self.in_file:
                raise RealSenseError(self.path, f"playback delivered {counts} frames where the file holds "
                                                f"{self.in_file}")
            if self.writer is None:
                raise RealSenseError(self.path, "playback delivered no colour frame")
            self.source.update({
                "frames_played": counts, "first_timestamp_ms": self.t0, "timestamp_domain": self.domain,
                "depth_frames_paired": len(self.depth_used),
                "max_colour_depth_offset_ms": round(max(self.offsets), 3),
                "depth_pixels_clipped": self.clipped, "notes": self.notes,
            })
            self.writer.close(metadata=self.source)
        except BaseException:
            if self.writer is not None and not self.writer.closed:
                self.writer.abort()
            raise

    def _write(self, lead: Timed, paired: dict[str, Timed | None], out: Path, overwrite: bool) -> None:
        """One colour frame, with the depth (and infrared) frame paired with it."""
        depth, infrared = paired["depth"], paired.get("infrared")
        if depth is None:
            raise RealSenseError(self.path, "its depth stream delivered no frame in playback")
        if self.last is not None and lead.time_ms <= self.last:
            raise RealSenseError(self.path, f"colour frame {lead.item.get_frame_number()} has timestamp "
                                            f"{lead.time_ms} ms, not after the previous frame's {self.last} ms")
        if self.t0 is None:
            self.t0 = lead.time_ms
            self.domain = str(lead.item.get_frame_timestamp_domain()).split(".")[-1]
        self.last = lead.time_ms
        scale = self.depth_scale if self.depth_scale > 0 else float(depth.item.as_depth_frame().get_units())
        if not scale > 0:
            raise RealSenseError(self.path, "states no depth units (depth_scale) for its depth stream")
        units, clipped = depth_to_contract_units(self._aligned_depth(depth.item, lead.item), scale)
        self.clipped += clipped
        self.offsets.append(abs(lead.time_ms - depth.time_ms))
        self.depth_used.add(depth.item.get_frame_number())
        metres = np.where(units > 0, units * CONTRACT_DEPTH_SCALE, np.nan)
        if self.writer is None:
            self.writer = self._make_writer(metres, out, overwrite)
        ir = None
        if self.ir is not None:
            if infrared is None:
                raise RealSenseError(self.path, "its infrared stream delivered no frame in playback")
            ir = np.ascontiguousarray(np.asanyarray(infrared.item.get_data()))
            if self.reproject is not None:
                ir = self.reproject(ir, metres, self.writer.camera.distance)
        self.writer.add(_rgb(self.rs, lead.item, self.colour.format()), units, ir,
                        time_s=(lead.time_ms - self.t0) / 1000.0)

    def _make_writer(self, metres: np.ndarray, out: Path, overwrite: bool) -> RecordingWriter:
        """The writer, with camera.json from the colour intrinsics and the camera's height over the
        table (given, or the median of the first frame's depth)."""
        if self.distance is None:
            valid = metres[np.isfinite(metres)]
            if valid.size == 0:
                raise RealSenseError(self.path, "its first depth frame has no reading; give the camera's height "
                                                "over the table (--distance)")
            distance = round(float(np.median(valid)), 4)
            self.source["distance_m"] = {"value": distance, "from": "median depth of the first frame"}
        else:
            distance = float(self.distance)
            self.source["distance_m"] = {"value": distance, "from": "given"}
        extra = {} if self.table_size is None else {"table_size": float(self.table_size)}
        p = self.pinhole
        camera = CameraInfo(width=p.width, height=p.height, fx=p.fx, fy=p.fy, cx=p.ppx, cy=p.ppy,
                            depth_scale=CONTRACT_DEPTH_SCALE, distance=distance, **extra)
        return RecordingWriter(out, camera, fps=self.fps, overwrite=overwrite, ir=self.ir is not None)


# ---------------------------------------------------------------------- writing an SDK file
#: The streams of a `SoftwareCamera`, laid out as on a D400: sensor, stream index, unique id, bytes per pixel.
SOFTWARE_STREAMS = {"depth": ("Stereo Module", 0, 0, 2), "infrared": ("Stereo Module", 1, 1, 1),
                    "color": ("RGB Camera", 0, 2, 3)}


class SoftwareCamera:
    """A RealSense camera made of software (`pyrealsense2.software_device`), to write real SDK files
    without a camera: `export_recording` uses it, and so do the tests.

    It is laid out like a D400: a "Stereo Module" sensor with depth (z16, `depth_scale` metres per
    unit, also stated as the sensor's depth_units option) and the left infrared imager (y8,
    index 1), and an "RGB Camera" sensor with colour (`colour`: "rgb8" or "bgr8"). `colour=None`,
    `depth_scale=None` or `infrared=False` leaves that stream out (to make the files an importer
    must refuse or warn about). Every stream has the pinhole `intrinsics` (no distortion) and its
    own frame rate (`fps`: one for all, or per stream name). The depth and IR imager sits
    `baseline` metres along the colour camera's x axis (0: the three streams co-located); the
    extrinsics between every pair of streams are registered, as a real camera's file has them.

    Use it once, either way: `with camera.recording(path): camera.feed(...)` records into an SDK
    file, `with camera.streaming(callback): ...` hands the frames to `callback` (what the SDK's
    processing blocks see of a live camera). Feed each stream's frames in time order, interleaved
    as a camera delivers them.
    """

    def __init__(self, intrinsics: Pinhole, *, colour: str | None = "rgb8", depth_scale: float | None = 0.001,
                 infrared: bool = True, fps: int | dict[str, int] = 30, baseline: float = 0.0,
                 name: str = "handfold software camera", serial_number: str = "0") -> None:
        if colour is not None and colour not in ("rgb8", "bgr8"):
            raise ValueError(f"colour must be 'rgb8', 'bgr8' or None, got {colour!r}")
        if depth_scale is not None and not (math.isfinite(depth_scale) and depth_scale > 0):
            raise ValueError(f"depth_scale must be a positive number of metres per unit, got {depth_scale!r}")
        rs = self.rs = load_sdk()
        self.intrinsics = intrinsics
        self.depth_scale = None if depth_scale is None else float(depth_scale)
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, name)
        self.device.register_info(rs.camera_info.serial_number, serial_number)
        formats = {"depth": None if depth_scale is None else rs.format.z16,
                   "infrared": rs.format.y8 if infrared else None,
                   "color": None if colour is None else getattr(rs.format, colour)}
        #: the sensors by name ("Stereo Module", "RGB Camera") and the stream profiles by stream name
        self.sensors: dict[str, Any] = {}
        self.profiles: dict[str, Any] = {}
        self._sensor_of: dict[str, Any] = {}
        for stream, (sensor_name, index, uid, bpp) in SOFTWARE_STREAMS.items():
            if formats[stream] is None:
                continue
            if sensor_name not in self.sensors:
                self.sensors[sensor_name] = self.device.add_sensor(sensor_name)
                if sensor_name == "Stereo Module" and self.depth_scale is not None:
                    self.sensors[sensor_name].add_read_only_option(rs.option.depth_units, self.depth_scale)
            rate = fps[stream] if isinstance(fps, dict) else fps
            kind = {"depth": rs.stream.depth, "infrared": rs.stream.infrared, "color": rs.stream.color}[stream]
            self.profiles[stream] = self.sensors[sensor_name].add_video_stream(
                self._video_stream(kind, index, uid, formats[stream], bpp, int(rate)))
            self._sensor_of[stream] = self.sensors[sensor_name]
        for a in self.profiles:
            for b in self.profiles:
                if a != b:  # p_b = p_a + t: the imager is at +baseline in the colour camera's frame
                    shift = baseline * ((a == "color") - (b == "color"))
                    extrinsics = rs.extrinsics()
                    extrinsics.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
                    extrinsics.translation = [-shift, 0.0, 0.0]
                    self.profiles[a].register_extrinsics_to(self.profiles[b], extrinsics)
        self._running = False
        self._used = False

    def _video_stream(self, kind: Any, index: int, uid: int, fmt: Any, bpp: int, fps: int) -> Any:
        rs, p = self.rs, self.intrinsics
        intrinsics = rs.intrinsics()
        intrinsics.width, intrinsics.height = p.width, p.height
        intrinsics.fx, intrinsics.fy, intrinsics.ppx, intrinsics.ppy = p.fx, p.fy, p.ppx, p.ppy
        intrinsics.model, intrinsics.coeffs = rs.distortion.none, [0.0] * 5
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid, stream.fmt, stream.bpp = kind, index, uid, fmt, bpp
        stream.width, stream.height, stream.fps, stream.intrinsics = p.width, p.height, fps, intrinsics
        return stream

    def _open(self, callback: Callable[[Any], None]) -> None:
        if self._used:
            raise RuntimeError("a SoftwareCamera records or streams once; make another")
        self._used = True
        for sensor_name, sensor in self.sensors.items():
            sensor.open([p for stream, p in self.profiles.items() if SOFTWARE_STREAMS[stream][0] == sensor_name])
            sensor.start(callback)
        self._running = True

    def _close(self) -> None:
        self._running = False
        for sensor in self.sensors.values():
            sensor.stop()
            sensor.close()

    @contextmanager
    def streaming(self, callback: Callable[[Any], None]) -> Iterator["SoftwareCamera"]:
        """Start every sensor with `callback` receiving the frames fed; stop them on leaving."""
        self._open(callback)
        try:
            yield self
        finally:
            self._close()

    @contextmanager
    def recording(self, path: str | Path, overwrite: bool = False) -> Iterator["SoftwareCamera"]:
        """Record every frame fed in the block into the SDK file `path` (a rosbag2 `.db3`, which is
        what SDK 2.59's recorder writes). The file is recorded beside `path` and renamed into place
        when the block ends without an error: it appears complete or not at all. An existing file
        is replaced only with `overwrite`."""
        path = Path(path)
        if path.suffix.lower() != ".db3":
            raise ValueError(f"{path}: the SDK ({getattr(self.rs, '__version__', '?')}) records rosbag2 files, "
                             "name it .db3")
        if path.exists() and (not overwrite or not path.is_file()):
            raise FileExistsError(f"{path} already exists" + ("; pass overwrite=True to replace it"
                                                              if path.is_file() else " and is not a file"))
        if not path.parent.is_dir():
            raise FileNotFoundError(f"the folder {path.parent} for the SDK file does not exist")
        scratch = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.partial-"))
        try:
            recorder = self.rs.recorder(str(scratch / path.name), self.device)
            try:
                with self.streaming(lambda frame: None):
                    yield self
            finally:
                recorder.pause()
                del recorder  # the recorder finishes the file when it is destroyed
            os.chmod(scratch / path.name, 0o644)
            os.replace(scratch / path.name, path)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)

    def feed(self, stream: str, pixels: np.ndarray, time_ms: float, frame_number: int) -> None:
        """Hand one frame of `stream` ("depth", "infrared" or "color") to its sensor, stamped
        `time_ms` (milliseconds, hardware clock) and `frame_number`: uint16 (H, W) depth in units of
        `depth_scale`, uint8 (H, W) infrared, uint8 (H, W, 3) colour in the stream's channel order.
        The SDK copies the pixels."""
        if not self._running:
            raise RuntimeError("feed frames inside `with camera.recording(...)` or `camera.streaming(...)`")
        if stream not in self.profiles:
            raise ValueError(f"this camera has no {stream!r} stream (it has {sorted(self.profiles)})")
        bpp = SOFTWARE_STREAMS[stream][3]
        p = self.intrinsics
        shape, dtype = {"depth": ((p.height, p.width), np.uint16), "infrared": ((p.height, p.width), np.uint8),
                        "color": ((p.height, p.width, 3), np.uint8)}[stream]
        if pixels.shape != shape or pixels.dtype != dtype:
            raise ValueError(f"{stream} frames must be {np.dtype(dtype).name} {shape}, got {pixels.dtype} "
                             f"{pixels.shape}")
        rs = self.rs
        frame = rs.software_video_frame()
        frame.pixels, frame.bpp, frame.stride = np.ascontiguousarray(pixels), bpp, p.width * bpp
        frame.timestamp, frame.domain = float(time_ms), rs.timestamp_domain.hardware_clock
        frame.frame_number = int(frame_number)
        frame.profile = self.profiles[stream].as_video_stream_profile()
        if stream == "depth":
            frame.depth_units = self.depth_scale
        self._sensor_of[stream].on_video_frame(frame)


def depth_to_sdk_units(units: np.ndarray, from_scale: float, to_scale: float) -> tuple[np.ndarray, int]:
    """uint16 depth in units of `from_scale` metres -> uint16 in units of `to_scale` metres (what a
    camera with that depth_scale reports), rounded and clipped to 65535; 0 ("no reading") stays 0
    and a reading never rounds down to it. Also returns how many pixels were clipped."""
    return _convert_depth(units, from_scale, to_scale, keep_readings=True)


def export_recording(folder: str | Path, path: str | Path, *, depth_scale: float = 0.001,
                     max_frames: int | None = None, overwrite: bool = False) -> Path:
    """Write the recording folder `folder` as the RealSense SDK file (`path`, a `.db3`) that a camera
    would have recorded of the same scene; returns `path`.

    What for: to try `import_realsense` (and everything after it) without a camera, on a shipped
    recording (notebook 01's last section), and to make real SDK files of known content for the
    tests' round trip. The file is written by the SDK itself: `SoftwareCamera` fed frame by frame
    and recorded by `pyrealsense2.recorder`, so the import reads what a Viewer recording holds.

    The file has a colour stream (rgb8) with every colour frame at its timestamp (timestamps.csv,
    as milliseconds), a depth stream (z16) with each depth frame at the timestamp of the colour
    frame it was taken with and at its own rate (a folder with depth every 3rd frame gives a depth
    stream at a third of the colour rate), converted from camera.json's depth_scale to
    `depth_scale` metres per unit (0.001: a D400's 1 mm; rounded, so finer depth loses its
    fractions of a unit), and an infrared stream (y8) when the folder has ir.mp4. Each stream
    states camera.json's intrinsics, and the extrinsics between them are registered. `max_frames`
    keeps only the first colour frames (and the depth frames among them).

    Limits: the streams are co-located, depth and IR seen through the colour camera (the folder
    holds them so; a real D400's imagers sit beside its colour camera, which the import undoes with
    `rs.align`); the colour and IR videos are lossy and are decoded before they are written, so an
    import encodes them a second time (a second generation of H.264 loss); lens distortion is
    none; ground_truth.json and recording.json's "source" are not carried; the folder is loaded
    whole into memory. Raises RecordingError for a folder that cannot be read, FileExistsError
    for an existing `path` without `overwrite`; nothing is left at `path` when it fails.
    """
    folder, path = Path(folder), Path(path)
    if max_frames is not None and not (isinstance(max_frames, int) and max_frames >= 1):
        raise ValueError(f"max_frames must be an integer >= 1 or None, got {max_frames!r}")
    rec = open_recording(folder)
    n = rec.n_frames if max_frames is None else min(max_frames, rec.n_frames)
    cam = rec.camera
    depth_frames = [(j, int(k)) for j, k in enumerate(rec.depth_frame_index) if k < n]
    if not depth_frames:
        raise RecordingError(f"{folder}: no depth frame among the first {n} colour frames")
    steps = np.diff([k for _, k in depth_frames])
    every = int(np.median(steps)) if steps.size else 1
    fps = float(rec.info.get("fps", rec.fps))
    rates = {"color": max(1, round(fps)), "infrared": max(1, round(fps)), "depth": max(1, round(fps / every))}
    camera = SoftwareCamera(Pinhole(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy), colour="rgb8",
                            depth_scale=depth_scale, infrared=rec.ir is not None, fps=rates,
                            name=f"handfold export of {folder.name}")
    depth_at = {k: j for j, k in depth_frames}
    times_ms = rec.timestamps[:n] * 1000.0
    clipped = 0
    with camera.recording(path, overwrite=overwrite):
        for k in range(n):  # the stereo module's frames first, then colour, as a D400 delivers them
            if k in depth_at:
                units, lost = depth_to_sdk_units(rec.depth_units[depth_at[k]], cam.depth_scale, depth_scale)
                clipped += lost
                camera.feed("depth", units, times_ms[k], depth_at[k])
            if rec.ir is not None:
                camera.feed("infrared", rec.ir[k], times_ms[k], k)
            camera.feed("color", rec.rgb[k], times_ms[k], k)
    if clipped:
        warnings.warn(f"{path}: {clipped} depth pixels lie beyond {65535 * depth_scale:.2f} m, the farthest "
                      f"{depth_scale} m units hold; clipped there", RealSenseWarning, stacklevel=2)
    return path
