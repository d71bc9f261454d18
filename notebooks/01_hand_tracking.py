# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 · Hand tracking: from a video to pick-and-place actions
#
# The paper's demonstrations are videos of a person smoothing and folding the cloth with one hand. A
# pick-and-place is read off the hand: MediaPipe Hands finds 21 landmarks per frame, the **thumb tip
# (4)** and **index tip (8)** come together when the fingers pinch the cloth (the *pick*) and part when
# they let go (the *place*). Between actions the hand leaves the view, and the still frames then are
# the observations the robot will learn from.
#
# Our recordings are synthetic (a rendered hand in the cloth world, `handfold.synthetic`), but they are
# read exactly like a RealSense recording of your own: `handfold.recording` loads the folder and
# `handfold.tracking` never looks at the ground truth. At the end we compare with it.
#
# What we fix relative to the paper's code: the pinch threshold is the tip distance **divided by the
# hand's size** (its code used 30 pixels, which depends on how far the hand is from the camera), grasp
# and release use **two thresholds with debouncing**, and a measured offset corrects MediaPipe's bias
# on a pinched index finger.

# %% tags=["parameters"]
recording = "../data/recordings/episode_000"   # any recording folder (or a plain video file)
max_frames = None          # track only the first N frames (None: all)
grasp_threshold = None     # None: the measured defaults of handfold.tracking.TrackerConfig
release_threshold = None
realsense_depth_scale = 0.001   # section 6: the SDK file's depth units, metres (a D400's 1 mm; a D405's 0.0001)
output_dir = "../outputs"

# %%
import json
import warnings
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from handfold.io import write_json_atomic
from handfold.recording import load_ground_truth, open_recording
from handfold.truth import match_actions
from handfold.tracking import TrackerConfig, extract_episode, pinch_signal, track_hands
from handfold.widgets import FrameScrubber, draw_frame, draw_signal

rec = open_recording(recording)
frames = rec.rgb if max_frames is None else rec.rgb[:max_frames]
print(f"{recording}: {rec.n_frames} frames at {rec.fps:.1f} fps, {rec.camera.width}x{rec.camera.height}, "
      f"depth every {rec.info.get('depth_every', 1)} frames, depth scale {rec.camera.depth_scale * 1000:.2f} mm")
print(f"tracking {len(frames)} frames")

# %% [markdown]
# ## 1. MediaPipe's landmarks
#
# We run MediaPipe Hands (legacy `solutions.hands` API, tracking mode) at 320x240, the size at which it
# was most accurate on these videos. Frames that are still and follow a frame without a hand are
# skipped: nothing is there to find. Each frame is also read **mirrored** by a second tracker, and the
# two readings of the hand are averaged: MediaPipe then sees a right hand as a left one and errs
# differently, and on the benchmark's recordings the average read two pinches right that one reading
# alone misread (`TrackerConfig(mirror=False)` reads once: `benchmarks/tracking.py` measures both
# speeds, and the README quotes them).

# %%
config = TrackerConfig()
if grasp_threshold is not None:
    config = replace(config, grasp_threshold=grasp_threshold)
if release_threshold is not None:
    config = replace(config, release_threshold=release_threshold)
track = track_hands(frames, config, n_frames=len(frames), progress=True)
print(f"hand found in {track.detected.sum()} of {track.n_frames} frames; "
      f"{track.bridged.sum()} frames bridged across short losses")
shown = [int(k) for k in np.flatnonzero(track.detected)[[0, len(np.flatnonzero(track.detected)) // 3]]]
fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
for ax, k in zip(axes, shown):
    draw_frame(ax, frames[k], track.landmarks[k], title=f"frame {k}")
plt.show()

# %% [markdown]
# ## 2. The pinch signal and its thresholds
#
# The distance between the thumb and index tips, divided by the hand's size (wrist to middle
# knuckle). An open hand reads about 1, a pinch 0.3-0.6. The histogram shows the two groups; the grasp
# threshold sits above the pinched group and the release threshold below the open one. The pixel
# distance of the paper's code, beside it, drifts with the hand's height above the table.

# %%
signal = pinch_signal(track, config)
pixels = pinch_signal(track, replace(config, mode="pixels"))
fig, axes = plt.subplots(1, 3, figsize=(13, 3.2), gridspec_kw={"width_ratios": [2.2, 1, 1]})
draw_signal(axes[0], track, config, fps=rec.fps)
axes[1].hist(signal[np.isfinite(signal)], bins=40, color="C0")
for t, c in zip(config.thresholds, ("C3", "C2")):
    axes[1].axvline(t, color=c, ls="--")
axes[1].set_xlabel("tip distance / hand size")
axes[2].hist(pixels[np.isfinite(pixels)], bins=40, color="C4")
axes[2].axvline(30, color="k", ls="--", label="paper: 30 px")
axes[2].set_xlabel("tip distance (px at 640x480)")
axes[2].legend(fontsize=7)
plt.tight_layout()
plt.show()

# %% [markdown]
# ## 3. Events, still frames and the extracted actions
#
# A grasp starts after `debounce` frames below the grasp threshold and ends after as many above the
# release threshold. The observation before an action is taken at the end of the last still,
# hand-free interval before the grasp, and the one after at the end of the first such interval after
# the release (both `observation_margin` frames from the interval's end): the cloth has settled there,
# and the hand is as far away as it gets.
#
# Thumb and index tips also meet in a fist, a thumbs-up or a pointing hand, so a grasp counts only if
# the hand holds it like a pinch (`TrackerConfig.posture`): seen for most of the grasp, the index
# neither folded into the palm nor straight, the other three fingers not curled in. A grasp that fails
# is dropped with a warning saying which test it failed (printed below, with the others).

# %%
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    episode = extract_episode(track, config, recording=str(recording))
for w in caught:
    print("warning:", w.message)
print(f"{len(episode.steps)} actions, {len(episode.complete_steps())} with both observations, "
      f"{len(episode.still_intervals)} still intervals")
for i, s in enumerate(episode.steps, 1):
    print(f"  {i:2d}: grasp frame {s.grasp_frame:4d}, release {s.release_frame:4d}, pick {np.round(s.pick, 1)}, "
          f"place {np.round(s.place, 1)}, observations {s.observation_before} / {s.observation_after}, "
          f"confidence {s.confidence:.2f}")

# %%
steps = episode.complete_steps()[:8]
cols = 4
rows = max(1, (len(steps) + cols - 1) // cols)
fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
for ax in axes.ravel():
    ax.set_axis_off()
for ax, (i, s) in zip(axes.ravel(), enumerate(steps, 1)):
    ax.imshow(frames[s.observation_before])
    ax.annotate("", xy=s.place, xytext=s.pick, arrowprops=dict(arrowstyle="->", color="lime", lw=2))
    ax.plot(*s.pick, "o", color="yellow", ms=5)
    ax.set_title(f"action {i}: frame {s.observation_before}", fontsize=8)
plt.suptitle("pick (yellow) -> place on the observation before each action")
plt.tight_layout()
plt.show()

# %% [markdown]
# ## 4. How right was it? (the ground truth, read only here)
#
# Synthetic recordings carry `ground_truth.json`: where the pads really met and parted, and when. The
# tracker never reads it; we compare with it here, in pixels and in centimetres on the table (one
# pixel of the 64x64 observations the network sees is 0.625 cm). A tracked step counts as a true
# action when their grasp intervals overlap by an IoU of at least 0.5 (`handfold.truth.match_actions`,
# the rule `benchmarks/tracking.py` scores with).

# %%
report = {"recording": str(recording), "frames": int(track.n_frames), "actions": len(episode.steps)}
if rec.has_ground_truth():
    gt = load_ground_truth(recording)
    rows = match_actions(episode, gt, rec.camera)
    for r in rows:
        print(f"  step {r['step'] + 1:2d} = true action {r['action'] + 1:2d}: frames off {r['grasp_frame_error']:+d} / "
              f"{r['release_frame_error']:+d}, pick {r['pick_px']:.1f} px = {r['pick_cm']:.2f} cm, "
              f"place {r['place_cm']:.2f} cm")
    report.update(matched=len(rows), pick_cm_median=float(np.median([r["pick_cm"] for r in rows])),
                  place_cm_median=float(np.median([r["place_cm"] for r in rows])),
                  true_actions_in_frames=sum(a["pinch_open_frame"] < len(frames) for a in gt["actions"]))
    print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in report.items()})

# %% [markdown]
# ## 5. Scrub through the video
#
# Drag the slider (or press play): the frame with its landmarks, and the pinch signal with the current
# frame marked, the thresholds, the grasps (orange) and the still intervals (black ticks). In a
# headless run only the first frame is drawn.

# %%
scrubber = FrameScrubber(frames, track, episode, config, fps=rec.fps)
scrubber

# %% [markdown]
# ## 6. Your own camera: a RealSense recording
#
# A RealSense camera records a take (the RealSense Viewer's record button, or
# `rs.config.enable_record_to_file` in a script) into one SDK file, a rosbag2 `.db3` (older SDKs wrote
# `.bag`): every frame of every stream as the camera delivered it, colour (rgb8), depth (z16, in the
# camera's units: 1 mm on a D400) and infrared (y8), each stream with its own timestamps and rate, and
# the intrinsics and extrinsics of its imagers. `handfold import-realsense` turns it into a recording
# folder like the shipped ones: the colour frames (`rgb.mp4`); for each, the depth frame nearest in
# time, aligned to the colour camera and converted to 0.25 mm units (`depth.npz`); the infrared moved
# onto the colour pixels (`ir.mp4`); the colour intrinsics (`camera.json`, the camera's height taken
# as the first frame's median depth); the frames' timestamps; and `recording.json` saying where it
# all came from. Tracking then reads it as it read ours:
#
# ```bash
# pip install 'handfold[realsense]'      # pyrealsense2 2.59.1: Linux and Windows wheels, none for macOS
# sudo apt-get install libusb-1.0-0      # Linux only: the wheel needs the system's libusb-1.0
# handfold import-realsense take.db3 --out data/my_recordings/take_000
# handfold track data/my_recordings/take_000
# ```
#
# No camera here, so we make the file one would have recorded of our scene: `export_recording` feeds
# the shipped recording, frame by frame, to a software RealSense device that the SDK records (depth
# at its own rate, every third frame). We import that file, track it as in section 1, and pair each
# action with the original one whose grasp it overlaps (the rule of section 4). The colour went
# through H.264 a second time and the depth through 1 mm units and back (at most 0.5 mm off), so the
# same actions should come out, picked and placed within a pixel or two (one pixel of the 64x64
# observations is 2.7 camera pixels). The exported streams share one viewpoint; a real D400's depth
# imager sits a few centimetres beside its colour camera, which the import undoes with `rs.align`.

# %%
import time

from handfold.realsense import RealSenseUnavailable, load_sdk

try:
    load_sdk()
    sdk_missing = None
except RealSenseUnavailable as err:
    sdk_missing = str(err)
if sdk_missing:
    print("section 6 skipped:", sdk_missing)
    report["realsense"] = {"available": False, "reason": sdk_missing}
else:
    from handfold.realsense import export_recording, import_realsense
    from handfold.recording import depth_agreement
    from handfold.truth import compare_episodes
    from handfold.widgets import plot_copy_check

    Path(output_dir).mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    sdk_file = export_recording(recording, Path(output_dir) / "01_take.db3", depth_scale=realsense_depth_scale,
                                max_frames=len(frames), overwrite=True)
    exported = time.perf_counter()
    source = import_realsense(sdk_file, Path(output_dir) / "01_take", overwrite=True, progress=False)
    imported = open_recording(source["out"])
    imported_at = time.perf_counter()
    print(f"{sdk_file.name}: {sdk_file.stat().st_size / 1e6:.1f} MB, frames {source['frames_in_file']}, "
          f"depth units {source['depth_units_m'] * 1000:.2f} mm; imported to {source['out']} "
          f"(camera {imported.camera.distance:.3f} m over the table)")

    imported_track = track_hands(imported.rgb, config, n_frames=imported.n_frames, progress=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        imported_episode = extract_episode(imported_track, config, recording=source["out"])
    for w in caught:
        print("warning:", w.message)
    tracked_at = time.perf_counter()

    pairs = compare_episodes(episode, imported_episode, rec.camera)  # section 4's rule, the original as truth
    for r in pairs:
        print(f"  action {r['action'] + 1:2d}: frames off {r['grasp_frame_error']:+d} / {r['release_frame_error']:+d}, "
              f"pick {r['pick_px']:.2f} px = {r['pick_cm']:.2f} cm, place {r['place_px']:.2f} px = "
              f"{r['place_cm']:.2f} cm apart")
    depth = depth_agreement(rec, imported)
    worst = {key: max((r[key] for r in pairs), default=float("nan"))
             for key in ("pick_px", "place_px", "pick_cm", "place_cm")}
    report["realsense"] = {
        "available": True, "file": str(sdk_file), "file_mb": round(sdk_file.stat().st_size / 1e6, 2),
        "depth_units_m": source["depth_units_m"], "frames_in_file": source["frames_in_file"],
        "frames": imported.n_frames, "distance_m": imported.camera.distance,
        "actions": len(imported_episode.steps), "original_actions": len(episode.steps), "matched": len(pairs),
        **{f"{key}_max": value for key, value in worst.items()},
        "frame_offsets": [[r["grasp_frame_error"], r["release_frame_error"]] for r in pairs],
        "depth_error_mm_max": depth["max_error_mm"], "depth_holes_kept": depth["holes_kept"],
        "depth_frames_compared": depth["frames"],
        "seconds": {"export": round(exported - started, 1), "import": round(imported_at - exported, 1),
                    "track": round(tracked_at - imported_at, 1)}}
    print(f"{len(imported_episode.steps)} actions from the SDK file, {len(episode.steps)} from the recording, "
          f"{len(pairs)} paired; picks at most {worst['pick_px']:.2f} px ({worst['pick_cm']:.2f} cm) apart, places "
          f"{worst['place_px']:.2f} px ({worst['place_cm']:.2f} cm); depth at most {depth['max_error_mm']:.2f} mm "
          f"off over {depth['frames']} depth frames")

    k = episode.steps[0].observation_before if episode.steps and episode.steps[0].observation_before is not None else 0
    plot_copy_check(imported.rgb[k], episode, imported_episode, imported.depth(imported.depth_index_near(k)),
                    rec.depth(rec.depth_index_near(k)), title="imported")
    plt.show()

# %%
out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
path = episode.save(out / "01_episode.json")
write_json_atomic(out / "01_hand_tracking.json", report, indent=2)
print("wrote", path, "and", out / "01_hand_tracking.json")
print("the whole recording set: `handfold track data/recordings/episode_000 --out ...` per episode")
