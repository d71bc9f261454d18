"""Recordings: what an overhead RGB-D-IR camera produced, on disk, synthetic or your own.

A recording is a folder (docs/design.md section 1):

    recording.json     format, version, frame count, frame rate, which streams exist, free "source" info
    camera.json        intrinsics, image size, depth scale, camera pose, table size, workspace crop
    rgb.mp4            the colour video
    depth.npz          uint16 array "depth" (K, H, W) in units of camera.json's depth_scale
                       (0 = no reading), or "depth_delta" (int16 frame-to-frame differences of it,
                       lossless and compact for still scenes), plus "frame_index" (K,): the colour
                       frame each depth frame was taken with (default: one per colour frame);
                       or a folder depth/ of 16-bit PNGs, one per colour frame
    ir.mp4             the infrared intensity video (cloth bright, table dark); optional
    timestamps.csv     "frame,time_s" per frame
    ground_truth.json  synthetic recordings only: the true events (read by tests and benchmarks only)

A file the RealSense SDK recorded (.db3 or .bag) becomes one with `handfold import-realsense`
(`handfold.realsense`); any other camera's by writing its colour frames to rgb.mp4, its depth
frames to depth.npz (or depth/*.png) and its camera intrinsics to camera.json;
`write_camera_json` documents the keys. `open_video` reads a plain video file when only tracking
is wanted, and `stream_video` streams the colour frames of either, decoded on another thread while
the tracker works.

Writing is atomic: `RecordingWriter` fills a hidden temporary folder beside the target and renames
it into place only when every stream is complete, so an interrupted write never leaves a folder
that looks like a recording.
"""

from __future__ import annotations

import json
import math
import os
import queue
import shutil
import tempfile
import threading
import weakref
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from .checks import FieldError, field, json_object, number_list
from .geometry import IR_THRESHOLD, PinholeCamera
from .io import write_json_atomic

FORMAT = "handfold-recording"
VERSION = 1
GROUND_TRUTH = "ground_truth.json"


class RecordingError(ValueError):
    """A recording folder or video that cannot be read as one; the message says what is wrong."""


# ---------------------------------------------------------------------- camera
#: camera.json's keys, in the order the file lists them.
CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "depth_scale", "distance", "x", "y", "yaw", "table_size",
               "workspace_crop", "ir_threshold")


@dataclass(frozen=True)
class CameraInfo(PinholeCamera):
    """The `camera.json` of a recording: the camera's pinhole model (`handfold.geometry`: image
    size, intrinsics, pose over the table, table size) with what the observation needs besides,
    the depth units, the workspace square if it is not the table's, and the cloth's IR threshold."""

    depth_scale: float = dataclass_field(kw_only=True)  # metres per depth unit (0.25 mm: an L515's)
    workspace_crop: tuple[int, int, int] | None = None  # (u0, v0, size) in pixels
    ir_threshold: int = IR_THRESHOLD

    @staticmethod
    def from_camera(camera) -> "CameraInfo":
        """From a `handfold.world.Camera` (what the synthetic recordings use)."""
        c = camera.config
        return CameraInfo(width=c.image_width, height=c.image_height, fx=c.fx, fy=c.fy, cx=c.cx, cy=c.cy,
                          depth_scale=c.depth_scale, distance=c.distance, x=c.x, y=c.y, yaw=c.yaw,
                          table_size=camera.table.size, workspace_crop=tuple(camera.workspace_crop()))

    def to_dict(self) -> dict:
        d = {key: getattr(self, key) for key in CAMERA_KEYS}
        d["workspace_crop"] = None if self.workspace_crop is None else list(self.workspace_crop)
        return d

    @staticmethod
    def from_dict(data: dict, where: str = "camera.json") -> "CameraInfo":
        """Read and check camera.json's fields: each of the right type, finite and in range, or a
        RecordingError naming the file (`where`) and the field."""
        required = ("width", "height", "fx", "fy", "cx", "cy", "depth_scale", "distance")
        try:
            data = json_object(data, where)
            missing = [k for k in required if k not in data]
            if missing:
                raise RecordingError(f"{where} lacks {missing}; it needs {list(required)}")
            unknown = set(data) - set(CameraInfo.__dataclass_fields__)
            if unknown:
                raise RecordingError(f"{where} has unknown keys {sorted(unknown)}")
            values: dict = {k: field(data, k, where, integer=True, minimum=1) for k in ("width", "height")}
            values.update({k: field(data, k, where, above=0.0) for k in ("fx", "fy", "depth_scale", "distance")})
            values.update({k: field(data, k, where) for k in ("cx", "cy", "x", "y", "yaw") if k in data})
            if "table_size" in data:
                values["table_size"] = field(data, "table_size", where, above=0.0)
            if "ir_threshold" in data:
                values["ir_threshold"] = field(data, "ir_threshold", where, integer=True, minimum=0, maximum=255)
            if data.get("workspace_crop") is not None:
                crop = number_list(data["workspace_crop"], f"{where}: workspace_crop", length=3, integer=True)
                if crop[2] <= 0 or crop[0] < 0 or crop[1] < 0:
                    raise RecordingError(f"{where}: workspace_crop must be [u0, v0, size] with u0, v0 >= 0 and "
                                         f"size > 0, got {data['workspace_crop']}")
                if crop[0] + crop[2] > values["width"] or crop[1] + crop[2] > values["height"]:
                    raise RecordingError(f"{where}: workspace_crop {crop} reaches past the "
                                         f"{values['width']}x{values['height']} image")
                values["workspace_crop"] = tuple(crop)
        except FieldError as err:
            raise RecordingError(str(err)) from None
        return CameraInfo(**values)

    def crop(self) -> tuple[int, int, int]:
        """The workspace square (u0, v0, size); computed from the table and pose if not stored."""
        if self.workspace_crop is not None:
            return self.workspace_crop
        return self.table_square()

    @property
    def workspace(self) -> tuple[int, int, int]:
        """The workspace square (u0, v0, size): `crop()`, as a `handfold.geometry.CameraModel` gives it."""
        return self.crop()


def write_camera_json(folder: Path, info: CameraInfo) -> None:
    """Write `camera.json` into a recording folder."""
    write_json_atomic(Path(folder) / "camera.json", info.to_dict())


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise RecordingError(f"{path} is not valid JSON: {err}") from err


def read_metadata(folder: str | Path) -> tuple[CameraInfo, dict]:
    """A recording folder's camera.json (required) and recording.json ({} when there is none), checked."""
    folder = Path(folder)
    cam, meta = folder / "camera.json", folder / "recording.json"
    if not cam.exists():
        raise RecordingError(f"{folder} has no camera.json (intrinsics and depth scale are needed)")
    camera = CameraInfo.from_dict(_read_json(cam), where=str(cam))
    return camera, check_recording_info(_read_json(meta), str(meta)) if meta.exists() else {}


def check_recording_info(info, where: str = "recording.json") -> dict:
    """recording.json's fields that the readers use: `frames` (an integer >= 1) and `fps` (> 0)."""
    try:
        json_object(info, where)
        if "frames" in info:
            field(info, "frames", where, integer=True, minimum=1)
        if "fps" in info:
            field(info, "fps", where, above=0.0)
    except FieldError as err:
        raise RecordingError(str(err)) from None
    return info


# ---------------------------------------------------------------------- writer
class _VideoEncoder:
    """H.264 (libx264, through imageio-ffmpeg's bundled ffmpeg) video writer; OpenCV reads it back."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float, crf: int, gray: bool) -> None:
        try:
            import imageio_ffmpeg
        except ImportError as err:  # pinned in requirements.txt
            raise RuntimeError("writing recordings needs imageio-ffmpeg (pip install imageio-ffmpeg)") from err
        self.gray = gray
        self._gen = imageio_ffmpeg.write_frames(
            str(path), size, fps=fps, codec="libx264", pix_fmt_in="gray" if gray else "rgb24",
            pix_fmt_out="yuv420p", macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-crf", str(crf), "-preset", "medium", "-threads", "1"])
        self._gen.send(None)

    def write(self, frame: np.ndarray) -> None:
        self._gen.send(np.ascontiguousarray(frame))

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()
            self._gen = None


def _depth_deltas(frames: list[np.ndarray]) -> np.ndarray | None:
    """The uint16 depth frames as int16 frame-to-frame differences (the first against zero), one
    frame at a time so that memory stays at one more copy of the frames; None when a difference
    does not fit int16."""
    out = np.empty((len(frames), *frames[0].shape), dtype=np.int16)
    previous = np.zeros(frames[0].shape, dtype=np.int32)
    for k, frame in enumerate(frames):
        current = frame.astype(np.int32)
        delta = current - previous
        if delta.min() < -32768 or delta.max() > 32767:
            return None
        out[k] = delta
        previous = current
    return out


class RecordingWriter:
    """Writes a recording folder frame by frame; `close()` makes it appear, atomically.

    RGB and IR are H.264 videos (constant quality `crf`); depth is kept for every `depth_every`-th
    frame (a depth camera may run slower than the colour one) and stored losslessly as uint16
    frame-to-frame differences in `depth.npz`, which a still scene compresses to almost nothing
    (as plain uint16 frames when a difference does not fit int16: readings past 8.19 m).
    Use it as a context manager: leaving the block by an exception removes the partial output.
    With `ir=False` the recording has no IR stream (a camera without one): no ir.mp4, and `add`
    takes None for it.
    """

    def __init__(self, path: str | Path, camera: CameraInfo, fps: float, overwrite: bool = False,
                 depth_every: int = 1, rgb_crf: int = 20, ir_crf: int = 16, ir: bool = True) -> None:
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} already exists; pass overwrite=True (or --overwrite) to replace it")
        parent = self.path.parent
        if not parent.is_dir():
            raise FileNotFoundError(f"the folder {parent} for the recording does not exist")
        if not os.access(parent, os.W_OK):
            raise PermissionError(f"cannot write into {parent}")
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps}")
        if not (isinstance(depth_every, int) and depth_every >= 1):
            raise ValueError(f"depth_every must be an integer >= 1, got {depth_every!r}")
        self.camera = camera
        self.fps = float(fps)
        self.depth_every = depth_every
        self.closed = False
        self.tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{self.path.name}.partial-"))
        size = (camera.width, camera.height)
        self._rgb: _VideoEncoder | None = None
        self._ir: _VideoEncoder | None = None
        try:
            self._rgb = _VideoEncoder(self.tmp / "rgb.mp4", size, self.fps, rgb_crf, gray=False)
            if ir:
                self._ir = _VideoEncoder(self.tmp / "ir.mp4", size, self.fps, ir_crf, gray=True)
        except BaseException:
            self.abort()
            raise
        self._depth: list[np.ndarray] = []
        self._depth_index: list[int] = []
        self._times: list[float] = []

    @property
    def n_frames(self) -> int:
        return len(self._times)

    def add(self, rgb: np.ndarray, depth_units: np.ndarray, ir: np.ndarray | None,
            time_s: float | None = None) -> None:
        """Append one frame: RGB uint8 (H, W, 3), depth uint16 (H, W), IR uint8 (H, W) (None when
        the writer was made with `ir=False`)."""
        if self.closed:
            raise RuntimeError("this recording is closed")
        h, w = self.camera.height, self.camera.width
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 of shape {(h, w, 3)}, got {rgb.dtype} {rgb.shape}")
        if depth_units.shape != (h, w) or depth_units.dtype != np.uint16:
            raise ValueError(f"depth must be uint16 of shape {(h, w)}, got {depth_units.dtype} {depth_units.shape}")
        if self._ir is None:
            if ir is not None:
                raise ValueError("this recording has no IR stream (made with ir=False); pass ir=None")
        elif ir is None or ir.shape != (h, w) or ir.dtype != np.uint8:
            got = "None" if ir is None else f"{ir.dtype} {ir.shape}"
            raise ValueError(f"ir must be uint8 of shape {(h, w)}, got {got}")
        self._rgb.write(rgb)
        if self._ir is not None:
            self._ir.write(ir)
        if self.n_frames % self.depth_every == 0:
            self._depth.append(depth_units.copy())
            self._depth_index.append(self.n_frames)
        self._times.append(self.n_frames / self.fps if time_s is None else float(time_s))

    def close(self, metadata: dict | None = None, ground_truth: dict | None = None) -> Path:
        """Finish every stream and move the folder into place; returns its path."""
        if self.closed:
            raise RuntimeError("this recording is already closed")
        if not self._times:
            self.abort()
            raise ValueError("a recording needs at least one frame")
        try:
            self._rgb.close()
            if self._ir is not None:
                self._ir.close()
            index = np.asarray(self._depth_index, dtype=np.int64)
            delta = _depth_deltas(self._depth)
            if delta is not None:
                np.savez_compressed(self.tmp / "depth.npz", depth_delta=delta, frame_index=index)
            else:  # readings past 8.19 m (or jumps as large) do not fit int16 differences: kept as they are
                np.savez_compressed(self.tmp / "depth.npz", depth=np.stack(self._depth), frame_index=index)
            lines = ["frame,time_s"] + [f"{i},{t:.6f}" for i, t in enumerate(self._times)]
            (self.tmp / "timestamps.csv").write_text("\n".join(lines) + "\n")
            write_camera_json(self.tmp, self.camera)
            if ground_truth is not None:
                write_json_atomic(self.tmp / GROUND_TRUTH, ground_truth)
            info = {"format": FORMAT, "version": VERSION, "frames": self.n_frames, "fps": self.fps,
                    "depth_frames": len(self._depth_index), "depth_every": self.depth_every,
                    "streams": {"rgb": "rgb.mp4", "depth": "depth.npz",
                                **({"ir": "ir.mp4"} if self._ir is not None else {}),
                                "timestamps": "timestamps.csv"},
                    "source": metadata or {}}
            write_json_atomic(self.tmp / "recording.json", info)
            os.chmod(self.tmp, 0o755)
            old = None
            if self.path.exists():  # keep the old recording until the new one is in place
                old = self.path.with_name(f".{self.path.name}.old-{os.getpid()}")
                os.replace(self.path, old)
            os.replace(self.tmp, self.path)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        except BaseException:
            self.abort()
            raise
        self.closed = True
        return self.path

    def abort(self) -> None:
        """Drop everything written so far."""
        for encoder in (self._rgb, self._ir):
            if encoder is not None:
                try:
                    encoder.close()
                except Exception:  # the partial output is being discarded anyway
                    pass
        shutil.rmtree(self.tmp, ignore_errors=True)
        self.closed = True

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and not self.closed:
            self.abort()
        elif not self.closed:
            self.close()


# ---------------------------------------------------------------------- reader
def put_until(frames: queue.Queue, item: object, stop: threading.Event, poll_s: float = 0.1) -> bool:
    """Put `item` into the bounded queue `frames`, waiting while it is full, unless `stop` is set
    first (a consumer that quit): the producer threads' hand-over. Returns whether it was put."""
    while not stop.is_set():
        try:
            frames.put(item, timeout=poll_s)
            return True
        except queue.Full:
            continue
    return False


def _open_capture(path: Path) -> cv2.VideoCapture:
    if not path.exists():
        raise RecordingError(f"video {path} does not exist")
    if path.stat().st_size == 0:
        raise RecordingError(f"video {path} is empty (0 bytes)")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise RecordingError(f"cannot open video {path}: corrupt, or a codec OpenCV lacks")
    return cap


def _read_video(path: Path, gray: bool = False) -> tuple[np.ndarray, float]:
    """Every frame of a video file as an array (T, H, W, 3) RGB uint8, or (T, H, W) for `gray`,
    and the frame rate the file states (0 when it states none)."""
    cap = _open_capture(path)
    frames = []
    fps = cap.get(cv2.CAP_PROP_FPS)
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            frames.append(frame[:, :, 0] if gray else frame[:, :, ::-1])
    finally:
        cap.release()
    if not frames:
        raise RecordingError(f"video {path} has no readable frames (corrupt or empty)")
    return np.ascontiguousarray(np.stack(frames)), float(fps) if fps and math.isfinite(fps) else 0.0


class VideoStream:
    """The RGB frames of a video file, decoded on a background thread a few frames ahead.

    For one pass over a long video (tracking): nothing is held but the frames in flight, and
    decoding (OpenCV releases the GIL) overlaps with the consumer's work. The file is checked when
    the stream is made; a video that opens but yields no frame raises when iterated. `len` is the
    frame count the container states (for progress bars), 0 when it states none.
    """

    def __init__(self, path: str | Path, ahead: int = 16, expected_frames: int | None = None) -> None:
        self.path = Path(path)
        #: what the stream noticed about the file (fewer frames than declared), for the caller to report
        self.notes: list[str] = []
        #: set when the stream ends: the video decoded to far fewer frames than declared (see `_short`)
        self.cut_short = False
        cap = _open_capture(self.path)
        count = cap.get(cv2.CAP_PROP_FRAME_COUNT)
        #: (width, height) the container states
        self.frame_size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        cap.release()
        self._len = int(count) if count and math.isfinite(count) and count > 0 else 0
        self.ahead = ahead
        self.expected_frames = expected_frames

    def __len__(self) -> int:
        return self._len

    def __iter__(self) -> Iterator[np.ndarray]:
        frames: queue.Queue = queue.Queue(maxsize=self.ahead)
        stop = threading.Event()
        end = object()

        def decode() -> None:
            try:
                cap = _open_capture(self.path)
                try:
                    while not stop.is_set():
                        ok, frame = cap.read()
                        if not ok:
                            break
                        rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)  # far faster than a numpy [::-1] copy
                        put_until(frames, rgb, stop)
                finally:
                    cap.release()
            except Exception as err:  # handed to the consumer, which raises it
                frames.put(err)
            finally:
                frames.put(end)

        def halt() -> None:
            stop.set()
            while thread.is_alive():  # unblock a decoder waiting on a full queue
                try:
                    frames.get(timeout=0.1)
                except queue.Empty:
                    pass
            thread.join()

        thread = threading.Thread(target=decode, name=f"decode {self.path.name}", daemon=True)
        thread.start()
        # a stream left half-read is halted at exit too: a decoder killed inside OpenCV aborts the process
        halt_once = weakref.finalize(thread, halt)
        count = 0
        try:
            while (item := frames.get()) is not end:
                if isinstance(item, Exception):
                    raise RecordingError(f"decoding {self.path} failed after {count} frames: {item}") from item
                count += 1
                yield item
            if count == 0:
                raise RecordingError(f"video {self.path} has no readable frames (corrupt or empty)")
            if self.expected_frames is not None and count != self.expected_frames:
                raise RecordingError(f"{self.path} has {count} frames where recording.json says "
                                     f"{self.expected_frames}: the streams disagree (truncated video?)")
            if self.expected_frames is None and count < self._len:
                self._short(count)
        finally:
            halt_once()

    def _short(self, count: int) -> None:
        """A video that decoded to fewer frames than its container declares: noted, and `cut_short`
        says when it is badly short (a file cut off: the rest of the demonstration is missing; a
        container that estimates its count from the duration can be off by a frame or two). The
        stream itself does not raise, so that what was read of it is not lost: its reader decides."""
        self.notes.append(f"{self.path} decoded to {count} of the {self._len} frames its container declares")
        self.cut_short = self._len - count > max(SHORT_FRAMES, SHORT_SHARE * self._len)


#: A plain video may decode to this many frames (or this share of them) fewer than its container
#: declares before it is refused as cut short.
SHORT_FRAMES = 2
SHORT_SHARE = 0.02


class TruncatedVideoError(RecordingError):
    """A video that decoded to far fewer frames than its container declares. `result` holds what
    was made of the frames there were (the tracker's episode), so that the work is not lost."""

    def __init__(self, message: str, result=None) -> None:
        super().__init__(message)
        self.result = result


def stream_video(path: str | Path) -> VideoStream:
    """The colour frames of a recording folder (its rgb.mp4) or of a plain video file, streamed.

    A folder must hold a valid camera.json whose image size is the video's, and its video must have
    the frame count recording.json states (checked when the stream ends); the depth and IR streams
    are not read (tracking needs colour only; `open_recording` reads and cross-checks them all).
    Without a frame count in recording.json, the video is compared with the count its container
    declares (`VideoStream.cut_short`, `notes`).
    """
    path = Path(path)
    if not path.is_dir():
        return VideoStream(path)
    camera, info = read_metadata(path)
    stream = VideoStream(path / "rgb.mp4", expected_frames=int(info["frames"]) if "frames" in info else None)
    if stream.frame_size != (camera.width, camera.height):
        raise RecordingError(f"{path}: rgb.mp4 is {stream.frame_size[0]}x{stream.frame_size[1]}, camera.json says "
                             f"{camera.width}x{camera.height}")
    return stream


class VideoFrames:
    """An RGB-only video (a plain file a user filmed), for tracking alone."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.rgb, fps = _read_video(self.path)
        self.fps = fps if fps > 0 else 30.0
        self.timestamps = np.arange(len(self.rgb)) / self.fps

    @property
    def n_frames(self) -> int:
        return len(self.rgb)

    @property
    def image_size(self) -> tuple[int, int]:
        return self.rgb.shape[1], self.rgb.shape[2]


def open_video(path: str | Path) -> VideoFrames:
    """Read a plain video file (any format OpenCV reads) for tracking; RGB only."""
    return VideoFrames(path)


class Recording:
    """A recording folder, loaded: RGB frames, depth (metres), IR, timestamps and the camera."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise RecordingError(f"{self.path} is not a recording folder (no such directory)")
        self.camera, self.info = read_metadata(self.path)
        self.rgb, _ = _read_video(self.path / "rgb.mp4")
        self.depth_units = self._load_depth()
        ir_path = self.path / "ir.mp4"
        self.ir = _read_video(ir_path, gray=True)[0] if ir_path.exists() else None
        self.timestamps = self._load_timestamps()
        n = len(self.rgb)
        lengths = {"rgb": n, "timestamps": len(self.timestamps)}
        if self.ir is not None:
            lengths["ir"] = len(self.ir)
        if "frames" in self.info:
            lengths["recording.json"] = int(self.info["frames"])
        if len(set(lengths.values())) != 1:
            raise RecordingError(f"{self.path}: the streams disagree on the number of frames: {lengths}")
        if self.depth_frame_index.size and (self.depth_frame_index[0] < 0 or self.depth_frame_index[-1] >= n):
            raise RecordingError(f"{self.path}: depth frames refer to colour frames beyond the video's {n}")
        h, w = self.rgb.shape[1:3]
        if (w, h) != (self.camera.width, self.camera.height) or self.depth_units.shape[1:] != (h, w):
            raise RecordingError(f"{self.path}: frame sizes disagree with camera.json "
                                 f"({self.camera.width}x{self.camera.height}): rgb {w}x{h}, "
                                 f"depth {self.depth_units.shape[2]}x{self.depth_units.shape[1]}")

    def _load_depth(self) -> np.ndarray:
        npz = self.path / "depth.npz"
        folder = self.path / "depth"
        index = None
        if npz.exists():
            try:
                with np.load(npz, allow_pickle=False) as data:
                    if "depth" in data:
                        depth = data["depth"]
                    elif "depth_delta" in data:
                        depth = np.cumsum(data["depth_delta"].astype(np.int32), axis=0)
                        if depth.min(initial=0) < 0 or depth.max(initial=0) > 65535:
                            raise RecordingError(f"{npz}: depth_delta does not add up to uint16 depth")
                        depth = depth.astype(np.uint16)
                    else:
                        raise RecordingError(f"{npz} holds neither 'depth' nor 'depth_delta'")
                    if "frame_index" in data:
                        index = data["frame_index"].astype(np.int64)
            except RecordingError:
                raise
            except Exception as err:
                raise RecordingError(f"{npz} cannot be read (truncated or corrupt?): {err}") from err
        elif folder.is_dir():
            files = sorted(folder.glob("*.png"))
            if not files:
                raise RecordingError(f"{folder} holds no PNG depth frames")
            depth = np.stack([cv2.imread(str(f), cv2.IMREAD_UNCHANGED) for f in files])
        else:
            raise RecordingError(f"{self.path} has no depth stream (depth.npz or depth/*.png)")
        if depth.ndim != 3 or depth.dtype != np.uint16:
            raise RecordingError(f"depth must be uint16 frames (T, H, W), got {depth.dtype} {depth.shape}")
        if index is None:
            index = np.arange(len(depth))
        if index.shape != (len(depth),) or (index.size > 1 and np.any(np.diff(index) <= 0)):
            raise RecordingError("depth frame_index must give one increasing colour-frame index per depth frame")
        self.depth_frame_index = index
        return depth

    def _load_timestamps(self) -> np.ndarray:
        path = self.path / "timestamps.csv"
        if not path.exists():
            fps = float(self.info.get("fps", 30.0))
            return np.arange(len(self.rgb)) / fps
        rows = path.read_text().strip().splitlines()[1:]
        try:
            times = np.array([float(r.split(",")[1]) for r in rows])
        except (IndexError, ValueError) as err:
            raise RecordingError(f"{path} must have lines 'frame,time_s': {err}") from err
        if not np.all(np.isfinite(times)):
            raise RecordingError(f"{path}: line {int(np.flatnonzero(~np.isfinite(times))[0]) + 2} has a time that is "
                                 "not a finite number")
        if times.size > 1 and np.any(np.diff(times) <= 0):
            raise RecordingError(f"{path}: timestamps must increase")
        return times

    @property
    def n_frames(self) -> int:
        return len(self.rgb)

    @property
    def fps(self) -> float:
        if len(self.timestamps) > 1:
            return float(1.0 / np.median(np.diff(self.timestamps)))
        return float(self.info.get("fps", 30.0))

    def depth_index_near(self, frame: int, within: tuple[int, int] | None = None) -> int | None:
        """Index into the depth stream of the depth frame nearest colour frame `frame`.

        With `within` = [start, end) only depth frames taken in that colour-frame interval count;
        None when there is none.
        """
        idx = self.depth_frame_index
        ok = np.ones(idx.shape, dtype=bool) if within is None else (idx >= within[0]) & (idx < within[1])
        if not ok.any():
            return None
        cand = np.flatnonzero(ok)
        return int(cand[np.argmin(np.abs(idx[cand] - frame))])

    def depth(self, index: int) -> np.ndarray:
        """Depth frame `index` of the depth stream in metres (NaN where the sensor had no reading)."""
        units = self.depth_units[index]
        d = units.astype(np.float32) * np.float32(self.camera.depth_scale)
        d[units == 0] = np.nan
        return d

    def frames(self) -> Iterator[np.ndarray]:
        """The RGB frames in order."""
        yield from self.rgb

    def has_ground_truth(self) -> bool:
        return (self.path / GROUND_TRUTH).exists()


def open_recording(path: str | Path) -> Recording:
    """Load a recording folder; raises RecordingError saying what is missing or inconsistent."""
    return Recording(path)


def _depth_m64(recording: Recording, index: int) -> np.ndarray:
    """Depth frame `index` in metres as float64 (NaN: no reading), exact to the recording's units."""
    units = recording.depth_units[index]
    return np.where(units > 0, units * float(recording.camera.depth_scale), np.nan)


def depth_agreement(original: Recording, copy: Recording) -> dict:
    """How a copy of a recording (one written out and read back through another format) keeps its
    depth: over every depth frame of `original` taken at a colour frame the copy has, compared with
    the copy's depth frame nearest it, `max_error_mm` (largest difference where both have a reading)
    and `holes_kept` (no reading exactly where the original had none), and `frames` compared."""
    worst, holes_kept, compared = 0.0, True, 0
    for j, frame in enumerate(original.depth_frame_index):
        if frame >= copy.n_frames:
            continue
        k = copy.depth_index_near(int(frame))
        if k is None:
            continue
        a, b = _depth_m64(original, j), _depth_m64(copy, k)
        if a.shape != b.shape:
            raise ValueError(f"depth frames of {a.shape} and {b.shape}: not copies of one recording")
        holes_kept &= bool(np.array_equal(np.isnan(a), np.isnan(b)))
        both = np.isfinite(a) & np.isfinite(b)
        if both.any():
            worst = max(worst, float(np.abs(a[both] - b[both]).max()) * 1000)
        compared += 1
    return {"max_error_mm": worst, "holes_kept": holes_kept, "frames": compared}


def load_ground_truth(path: str | Path) -> dict:
    """The synthetic ground truth of a recording. For tests and benchmarks only: the pipeline's
    stages infer everything from the camera streams and must never call this."""
    gt = Path(path) / GROUND_TRUTH
    if not gt.exists():
        raise RecordingError(f"{path} has no {GROUND_TRUTH} (only synthetic recordings have one)")
    return json.loads(gt.read_text())
