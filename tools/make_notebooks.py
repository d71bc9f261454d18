"""Write the course notebooks from their cell sources (kept here so diffs stay readable).

    python tools/make_notebooks.py
"""

import hashlib
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

ROOT = Path(__file__).resolve().parents[1]


def notebook(cells):
    nb = new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    out = []
    for k, (kind, src) in enumerate(cells):
        # ids from the position and text, so regenerating an unchanged cell leaves it as it was
        cell_id = hashlib.sha1(f"{k}:{src.strip()}".encode()).hexdigest()[:8]
        if kind == "md":
            out.append(new_markdown_cell(src.strip(), id=cell_id))
        else:
            cell = new_code_cell(src.strip(), id=cell_id)
            if kind == "parameters":
                cell.metadata["tags"] = ["parameters"]
            out.append(cell)
    nb.cells = out
    return nb


CLOTH_WORLD = [
    ("md", """
# 00 · The cloth world

The paper learns from a person folding a 22 x 22 cm fleece on a 40 x 40 cm foam table, watched by an
overhead RealSense L515. We have neither the cloth nor the camera, so the course runs in a **cloth
world**: a position-based-dynamics fabric (numba), an overhead camera that renders depth, an IR-like
intensity image and RGB, and scripted demonstrators that play the human.

This notebook shows:
1. the camera and what it sees of a crumpled cloth (depth, IR, RGB);
2. the paper's metrics: coverage (ISC), IoU after best rigid alignment, success;
3. one demonstration from crumpled to the twice-folded triangle, as a strip of frames;
4. a demonstrator that acts only on what the camera shows, as a person does;
5. the same world as a Gymnasium environment.
"""),
    ("parameters", """
seed = 3            # which crumpled cloth to start from
max_actions = 15    # the paper's episode length
output_dir = "../outputs"
"""),
    ("code", """
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from handfold.io import write_json_atomic
from handfold.world import ClothWorld, ScriptedDemonstrator, cloth_mask, crumpled, episode_success
from handfold.world.metrics import rasterize

world = ClothWorld(seed=seed)
print("cloth:", world.config.cloth)
print("camera:", world.config.camera)
print("workspace crop (u0, v0, size) in camera pixels:", world.camera.workspace_crop())
"""),
    ("md", """
## 1. The camera

The camera looks straight down from 0.70 m. Every conversion between pixels and the table goes
through `world.camera`: `project`, `pixel_to_table`, `table_to_pixel`, and the uint16 depth encoding
a recording stores (0.25 mm per unit, like the L515). A round trip:
"""),
    ("code", """
point = np.array([0.05, -0.03, 0.012])           # metres: a point 12 mm above the table
u, v, depth = world.camera.project(point)
back = world.camera.pixel_to_table(np.array([u, v]), height=point[2])
print(f"pixel ({u:.1f}, {v:.1f}), depth {depth:.4f} m -> back to {back.round(5)}")
print("as stored:", world.camera.depth_to_uint16(np.array([depth])), "units")
"""),
    ("md", """
## 2. A crumpled cloth, as the camera sees it

`crumpled(world, seed)` drags a flat cloth about, lifts it by one point and lays it down in a heap.
Depth is shown as height above the table; the IR image makes the cloth bright and the foam dark, so
the cloth mask is a threshold (`cloth_mask`, IR > 30, as the paper's code).
"""),
    ("code", """
world.set_state(crumpled(world, seed))
frame = world.render()

def show(frame, title):
    cam = world.camera
    fig, ax = plt.subplots(1, 4, figsize=(15, 3.8))
    h = cam.crop(cam.height_from_depth(frame.depth)) * 1000
    ax[0].imshow(cam.crop(frame.rgb)); ax[0].set_title("RGB")
    im = ax[1].imshow(h, cmap="viridis", vmin=0, vmax=max(10, np.nanpercentile(h, 99.5)))
    ax[1].set_title("height above table (mm)"); fig.colorbar(im, ax=ax[1], fraction=0.046)
    ax[2].imshow(cam.crop(frame.ir), cmap="gray"); ax[2].set_title("IR intensity")
    ax[3].imshow(cam.crop(cloth_mask(frame.ir)), cmap="gray"); ax[3].set_title("mask: IR > 30")
    for a in ax: a.axis("off")
    fig.suptitle(title); plt.show()

m = world.measure(frame)
show(frame, f"crumpled (seed {seed}): coverage {m.coverage:.2f}, IoU {m.iou:.2f}")
"""),
    ("md", """
## 3. The metrics

- **Coverage** is the mask's area over a flat cloth's; its best value over an episode is the paper's
  intermediate smoothing coverage (ISC).
- **IoU** compares the mask with the goal, the cloth folded twice into the small triangle, after the
  rotation and shift that match them best (searched over the full circle and every pixel shift).
- **Success** stands in for the paper's visual judgement: best IoU >= 0.80 with a silhouette small
  enough (coverage <= 0.35) to be the four-layer triangle. An ideal single fold scores at most 0.5.
"""),
    ("md", """
## 4. A demonstration

The privileged demonstrator (`ScriptedDemonstrator`, the *oracle*) knows where every particle is.
It smooths by pulling a visible point of the cloth to where that very point belongs in the
best-fitting flat square (trying a few candidates on a copy of the simulation), then folds corner to
corner twice. It is a fine planner and a poor teacher: what it does depends on which particle is
which, which no camera shows, so section 4b's demonstrator, which only sees, performs the shipped
recordings and is the evaluation's Human.
"""),
    ("code", """
demo = ScriptedDemonstrator(world, seed=seed, max_actions=max_actions)
frames, history, actions = [world.render()], [m], []
while (action := demo.step()) is not None:
    frames.append(world.render())
    history.append(world.measure(frames[-1]))
    actions.append(action)
    print(f"action {len(actions):2d} {action.phase:6s} grasp {action.grasp_width * 1000:4.0f} mm  "
          f"coverage {history[-1].coverage:.3f}  IoU {history[-1].iou:.3f}")

best, success = episode_success(history)
isc = max(h.coverage for h in history)
print(f"\\nactions {len(actions)}, ISC {isc:.3f}, best IoU {history[best].iou:.3f} at step {best}, success {success}")
"""),
    ("code", """
n = len(frames)
fig, ax = plt.subplots(1, n, figsize=(2.1 * n, 2.4))
for k, (f, h) in enumerate(zip(frames, history)):
    ax[k].imshow(world.camera.crop(f.rgb)); ax[k].axis("off")
    ax[k].set_title(f"{k}: c {h.coverage:.2f}\\nIoU {h.iou:.2f}", fontsize=8)
plt.suptitle("the demonstration, step by step"); plt.show()

fig, ax = plt.subplots(figsize=(6, 3))
ax.plot([h.coverage for h in history], "o-", label="coverage")
ax.plot([h.iou for h in history], "s-", label="IoU with goal")
ax.axhline(0.80, color="gray", ls="--", lw=0.8, label="success IoU")
ax.set_xlabel("step"); ax.set_ylim(0, 1.05); ax.legend(); plt.show()
"""),
    ("md", """
The smoothed state (just before the first fold) and the final triangle, in all three channels, and
the final mask with the best-aligned goal drawn over it:
"""),
    ("code", """
phases = [a.phase for a in actions]
before_fold = phases.index("fold1") if "fold1" in phases else len(actions)
show(frames[before_fold], f"smoothed: coverage {history[before_fold].coverage:.2f}")
show(frames[-1], f"folded: IoU {history[-1].iou:.2f}")

from handfold.world.metrics import best_iou
mask = world.metric_mask(frames[-1])
fit = best_iou(mask, world.goal, world.metric_pixel_size)
goal = rasterize(world.goal, mask.shape, world.metric_pixel_size, fit.angle)
fig, ax = plt.subplots(1, 2, figsize=(7, 3.5))
ax[0].imshow(mask, cmap="gray"); ax[0].set_title("final mask")
ax[1].imshow(goal, cmap="gray"); ax[1].set_title(f"goal at {np.degrees(fit.angle):.0f} deg (IoU {fit.iou:.2f})")
for a in ax: a.axis("off")
plt.show()
"""),
    ("md", """
## 4b. A demonstrator that only sees

A learner sees depth and IR images, not particles, so a teacher whose choices depend on particle
identities cannot be imitated. `SeeingDemonstrator` is handed exactly what the camera gives (the
depth and IR images of a frame, the camera model and the cloth's size) and never the world. It keeps
in mind a square of the cloth's size fitted to the outline it sees, pulls the cloth edge into the
largest uncovered part of that square, and folds once the cloth covers 96% of its area. Below, from
the same crumpled start: its view (height above the table, the square it aims for, its next pull),
then both demonstrators' coverage after each action. It performed the shipped recordings.
"""),
    ("code", """
from handfold.world import SeeingDemonstrator, View

world.set_state(crumpled(world, seed))
seeing = SeeingDemonstrator.for_world(world, seed=seed, max_actions=max_actions)
view = View.of(world.render(noise=False))
mask, height = seeing.grid.read(view)
first = seeing.decide(view)
fig, ax = plt.subplots(figsize=(4, 4))
half = world.config.table.half
ax.imshow(height * 1000, origin="lower", extent=[-half, half, -half, half], cmap="viridis")
corners = seeing.square.corners(seeing.width, seeing.length)
square = np.vstack([corners, corners[:1]])
ax.plot(square[:, 0], square[:, 1], "w-", lw=1, label="target square")
ax.annotate("", first.place, first.pick, arrowprops=dict(arrowstyle="->", color="r", lw=2))
ax.set_title("what it sees: height (mm), its first pull"); ax.legend(loc="lower left", fontsize=7); plt.show()

world.set_state(crumpled(world, seed))
seeing = SeeingDemonstrator.for_world(world, seed=seed, max_actions=max_actions)
seen_history = [world.measure()]
while (action := seeing.step(world)) is not None:
    seen_history.append(world.measure())
    print(f"action {len(seen_history) - 1:2d} {action.phase:6s} grasp {action.grasp_width * 1000:4.0f} mm  "
          f"coverage {seen_history[-1].coverage:.3f}  IoU {seen_history[-1].iou:.3f}")
seen_best, seen_success = episode_success(seen_history)
print(f"seeing demonstrator: {len(seen_history) - 1} actions, ISC {max(h.coverage for h in seen_history):.3f}, "
      f"best IoU {seen_history[seen_best].iou:.3f}, success {seen_success}")

fig, ax = plt.subplots(figsize=(6, 3))
ax.plot([h.coverage for h in history], "o-", label="privileged (oracle)")
ax.plot([h.coverage for h in seen_history], "s-", label="seeing")
ax.set_xlabel("actions"); ax.set_ylabel("coverage"); ax.set_ylim(0, 1.05); ax.legend(); plt.show()
"""),
    ("md", """
Over 50 crumpled starts no recording or evaluation uses, `benchmarks/demonstrator.py` measures how
often each demonstrator smooths within 10 actions and folds the triangle, and how often the seeing
demonstrator's action stays the same when the view changes in ways a camera cannot tell apart.
"""),
    ("md", """
## 5. The same world as a Gymnasium environment

`handfold/ClothFold-v0` takes `[pick_u, pick_v, place_u, place_v]` in camera pixels; the grasp width
follows the paper's heuristic. `info` carries the metrics.
"""),
    ("code", """
import gymnasium as gym

env = gym.make("handfold/ClothFold-v0", initial_state="smooth", max_steps=15)
obs, info = env.reset(seed=seed)
print({k: v.shape for k, v in obs.items()}, {k: round(v, 3) for k, v in info.items() if isinstance(v, float)})
u0, v0, size = env.unwrapped.world.camera.workspace_crop()
obs, reward, terminated, truncated, info = env.step([u0 + size * 0.5, v0 + size * 0.5, u0 + size * 0.6, v0 + size * 0.5])
print("after one step:", {k: (round(v, 3) if isinstance(v, float) else v) for k, v in info.items()})
env.close()
"""),
    ("code", """
out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
summary = {"seed": seed, "actions": len(actions), "isc": isc, "best_iou": history[best].iou, "success": success,
           "steps": [h.to_dict() for h in history], "episode_actions": [a.to_dict() for a in actions],
           "seeing": {"actions": len(seen_history) - 1, "isc": max(h.coverage for h in seen_history),
                      "best_iou": seen_history[seen_best].iou, "success": seen_success,
                      "steps": [h.to_dict() for h in seen_history]}}
write_json_atomic(out / "00_cloth_world.json", summary, indent=2)
print("wrote", out / "00_cloth_world.json")
"""),
]


HAND_TRACKING = [
    ("md", """
# 01 · Hand tracking: from a video to pick-and-place actions

The paper's demonstrations are videos of a person smoothing and folding the cloth with one hand. A
pick-and-place is read off the hand: MediaPipe Hands finds 21 landmarks per frame, the **thumb tip
(4)** and **index tip (8)** come together when the fingers pinch the cloth (the *pick*) and part when
they let go (the *place*). Between actions the hand leaves the view, and the still frames then are
the observations the robot will learn from.

Our recordings are synthetic (a rendered hand in the cloth world, `handfold.synthetic`), but they are
read exactly like a RealSense recording of your own: `handfold.recording` loads the folder and
`handfold.tracking` never looks at the ground truth. At the end we compare with it.

What we fix relative to the paper's code: the pinch threshold is the tip distance **divided by the
hand's size** (its code used 30 pixels, which depends on how far the hand is from the camera), grasp
and release use **two thresholds with debouncing**, and a measured offset corrects MediaPipe's bias
on a pinched index finger.
"""),
    ("parameters", """
recording = "../data/recordings/episode_000"   # any recording folder (or a plain video file)
max_frames = None          # track only the first N frames (None: all)
grasp_threshold = None     # None: the measured defaults of handfold.tracking.TrackerConfig
release_threshold = None
output_dir = "../outputs"
"""),
    ("code", """
import json
import warnings
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from handfold.io import write_json_atomic
from handfold.recording import load_ground_truth, open_recording
from handfold.tracking import TrackerConfig, extract_episode, pinch_signal, track_hands
from handfold.widgets import FrameScrubber, draw_frame, draw_signal

rec = open_recording(recording)
frames = rec.rgb if max_frames is None else rec.rgb[:max_frames]
print(f"{recording}: {rec.n_frames} frames at {rec.fps:.1f} fps, {rec.camera.width}x{rec.camera.height}, "
      f"depth every {rec.info.get('depth_every', 1)} frames, depth scale {rec.camera.depth_scale * 1000:.2f} mm")
print(f"tracking {len(frames)} frames")
"""),
    ("md", """
## 1. MediaPipe's landmarks

We run MediaPipe Hands (legacy `solutions.hands` API, tracking mode) at 320x240, the size at which it
was most accurate on these videos. Frames that are still and follow a frame without a hand are
skipped: nothing is there to find. Each frame is also read **mirrored** by a second tracker, and the
two readings of the hand are averaged: MediaPipe then sees a right hand as a left one and errs
differently, and on the benchmark's recordings the average read two pinches right that one reading
alone misread (`TrackerConfig(mirror=False)` reads once, about 10% faster).
"""),
    ("code", """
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
"""),
    ("md", """
## 2. The pinch signal and its thresholds

The distance between the thumb and index tips, divided by the hand's size (wrist to middle
knuckle). An open hand reads about 1, a pinch 0.3-0.6. The histogram shows the two groups; the grasp
threshold sits above the pinched group and the release threshold below the open one. The pixel
distance of the paper's code, beside it, drifts with the hand's height above the table.
"""),
    ("code", """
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
"""),
    ("md", """
## 3. Events, still frames and the extracted actions

A grasp starts after `debounce` frames below the grasp threshold and ends after as many above the
release threshold. The observation before an action is the last still, hand-free frame before the
grasp; the one after is the first such frame after the release.
"""),
    ("code", """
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
"""),
    ("code", """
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
"""),
    ("md", """
## 4. How right was it? (the ground truth, read only here)

Synthetic recordings carry `ground_truth.json`: where the pads really met and parted, and when. The
tracker never reads it; we compare with it here, in pixels and in centimetres on the table (one
pixel of the 64x64 observations the network sees is 0.625 cm).
"""),
    ("code", """
report = {"recording": str(recording), "frames": int(track.n_frames), "actions": len(episode.steps)}
if rec.has_ground_truth():
    gt = load_ground_truth(recording)
    camera = rec.camera.to_camera()
    rows = []
    for s in episode.steps:
        truth = min(gt["actions"], key=lambda a: abs(a["pinch_close_frame"] - s.grasp_frame))
        def cm(pixel, point):
            xy = camera.pixel_to_table(np.array(pixel), point["world"][2])[:2]
            return float(np.linalg.norm(xy - np.array(point["world"][:2])) * 100)
        rows.append({"grasp_frame_error": s.grasp_frame - truth["pinch_close_frame"],
                     "release_frame_error": s.release_frame - truth["pinch_open_frame"],
                     "pick_px": float(np.linalg.norm(np.array(s.pick) - truth["pick"]["pixel"])),
                     "pick_cm": cm(s.pick, truth["pick"]), "place_cm": cm(s.place, truth["place"])})
    for i, r in enumerate(rows, 1):
        print(f"  {i:2d}: frames off {r['grasp_frame_error']:+d} / {r['release_frame_error']:+d}, "
              f"pick {r['pick_px']:.1f} px = {r['pick_cm']:.2f} cm, place {r['place_cm']:.2f} cm")
    report.update(pick_cm_median=float(np.median([r["pick_cm"] for r in rows])),
                  place_cm_median=float(np.median([r["place_cm"] for r in rows])),
                  true_actions_in_frames=sum(a["pinch_open_frame"] < len(frames) for a in gt["actions"]))
    print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in report.items()})
"""),
    ("md", """
## 5. Scrub through the video

Drag the slider (or press play): the frame with its landmarks, and the pinch signal with the current
frame marked, the thresholds, the grasps (orange) and the still intervals (black ticks). In a
headless run only the first frame is drawn.
"""),
    ("code", """
scrubber = FrameScrubber(frames, track, episode, config, fps=rec.fps)
scrubber
"""),
    ("code", """
out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
path = episode.save(out / "01_episode.json")
write_json_atomic(out / "01_hand_tracking.json", report, indent=2)
print("wrote", path, "and", out / "01_hand_tracking.json")
print("the whole recording set: `handfold track data/recordings/episode_000 --out ...` per episode")
"""),
]


BUILDING_THE_DATASET = [
    ("md", """
# 02 · Building the dataset

Notebook 01 turned a video into pick-and-place actions in camera pixels. The network of notebook 03
wants something else: **64x64 depth observations of the cloth** with the pick and place as pixels of
that image, many of them. This notebook builds that dataset from all 15 demonstrations:

1. the still frames tracking chose as observations, and the cloth mask from the IR image;
2. the 64x64 observation: workspace crop, mask, height above the table, background 0;
3. the labels: pick snapped onto the cloth before the action, place onto the cloth after it;
4. augmentation x20: rotation, flips, scale, depth scale, noise;
5. heatmaps and negative samples, as the network will see them;
6. the stored dataset (split by episode, 10 training / 5 validation) that notebook 03 reads.

What the paper's code got wrong, and what `handfold.dataset` does instead:
- its augmentation call passed arguments in the wrong order, so **scale and depth-scale
  augmentation never ran**; here each transform is tested to change what it should;
- it drew heatmaps with **sigma 3 in training and 2 at test time**; here one constant,
  `HEATMAP_SIGMA`, serves both;
- depth was min-max normalised per image, which hides how thick the cloth is; here the observation
  is the **height above the table over a fixed 5 cm range**, so two layers read twice one layer;
- actions whose pick or place needed a long snap onto the mask were trained on silently; here they
  are **dropped with a reason**, and every snap distance is reported.
"""),
    ("parameters", """
episodes = "../data/episodes/*.json"   # tracked episodes (`handfold track`); a glob or a list of files
recordings = "../data/recordings"      # used to (re-)track when no episode files are found
retrack = False          # True: run the hand tracker over every recording again (~10 s each)
max_episodes = None      # use only the first N episodes (None: all 15)
validation = 5           # episodes kept for validation (the last by name), as the paper
augment_factor = 20      # samples per action, the original included (the paper: x20)
output_dir = "../outputs"
dataset_dir = None       # None: {output_dir}/dataset, where notebook 03 reads it
"""),
    ("code", """
import glob
import json
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from handfold.dataset import (HEATMAP_SIGMA, HEIGHT_RANGE, AugmentConfig, DatasetConfig, ObservationGeometry,
                              augment_action, build_dataset, label_episode, load_dataset, random_negative_pick,
                              resolve_recording)
from handfold.dataset.visuals import augmentation_before_after, heatmap_panel, sample_grid
from handfold.io import write_json_atomic
from handfold.recording import open_recording
from handfold.tracking import Episode

out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
files = sorted(glob.glob(episodes)) if isinstance(episodes, str) else [str(f) for f in episodes]
if retrack or not files:
    # no tracked episodes yet (or asked to): track every recording, as notebook 01 did for one
    from handfold.tracking import TrackingWarning, track_recording
    (out / "episodes").mkdir(exist_ok=True)
    folders = sorted(p for p in Path(recordings).glob("episode_*") if p.is_dir())[:max_episodes]
    files = []
    for folder in folders:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TrackingWarning)
            episode, _ = track_recording(folder)
        files.append(str(episode.save(out / "episodes" / f"{folder.name}.json")))
files = files[:max_episodes]
print(f"{len(files)} tracked episodes:", [Path(f).stem for f in files])
"""),
    ("md", """
## 1. Observation frames and the IR mask

Tracking chose, for every action, a still frame without the hand before it and one after it. The
recording's depth stream runs at a third of the colour rate, so the observation uses the depth frame
nearest that frame *within the same still interval* (and the IR frame taken with it). The cloth is
masked by a threshold on the IR image (IR > 30, as the paper): the fleece reflects far more infrared
than the foam table, whatever its colour.
"""),
    ("code", """
config = DatasetConfig(validation=validation, augment=AugmentConfig(factor=augment_factor))
rec = open_recording(resolve_recording(Episode.load(files[0]).recording, files[0]))
labels = label_episode(files[0], config, recording=rec)
first = labels.actions[0]
frame = first.frames[0]
u0, v0, size = labels.geometry.crop
crop = lambda img: img[v0:v0 + size, u0:u0 + size]
k = rec.depth_index_near(frame)
fig, ax = plt.subplots(1, 4, figsize=(14, 3.4))
ax[0].imshow(rec.rgb[frame]); ax[0].add_patch(plt.Rectangle((u0, v0), size, size, fill=False, color="yellow"))
ax[0].set_title(f"frame {frame} and the workspace crop")
ax[1].imshow(crop(rec.ir[frame]), cmap="gray"); ax[1].set_title("IR (cropped)")
ax[2].imshow(crop(rec.ir[frame]) > rec.camera.ir_threshold, cmap="gray")
ax[2].set_title(f"mask: IR > {rec.camera.ir_threshold}")
im = ax[3].imshow(crop(rec.camera.distance - rec.depth(k)) * 1000, cmap="viridis", vmin=0, vmax=40)
ax[3].set_title("height above the table (mm)"); fig.colorbar(im, ax=ax[3], fraction=0.046)
for a in ax: a.axis("off")
plt.show()
print(f"{labels.name}: {labels.steps} steps, {len(labels.actions)} usable, workspace crop {labels.geometry.crop}")
"""),
    ("md", """
## 2. The 64x64 observation and its labels

`observe(depth, ir, geometry)` is the one function that makes an observation, here from a recording
and in notebook 04 from the cloth world's camera (640x480: the geometry, crop and camera height, makes
both agree). The mask is resized by nearest neighbour and the height by averaging over cloth pixels
only, so the cloth's edge is not darkened by the table. Height is divided by a fixed
`HEIGHT_RANGE` = 5 cm, so one layer of the 8 mm fleece reads ~0.16 everywhere.

The tracked pick and place (camera pixels) map into the 64x64 image and snap onto the cloth: the
pick to the nearest pixel of the *eroded* mask before the action, the place to the eroded mask
*after* it (where the held point ended up), as the paper's code. The hollow circle is where tracking
put the point; the arrow starts where it was snapped to.
"""),
    ("code", """
acts = labels.actions[:12]
fig = sample_grid([a.observation.depth for a in acts], [a.observation.mask for a in acts],
                  [a.pick for a in acts], [a.place for a in acts],
                  [f"step {a.step}: snap {a.pick_snap_px:.1f} / {a.place_snap_px:.1f} px" for a in acts])
for ax, a in zip(fig.axes, acts):
    ax.plot(*a.pick_raw, "o", mfc="none", mec="yellow", ms=7)
    ax.plot(*a.place_raw, "o", mfc="none", mec="red", ms=7)
plt.show()
for d in labels.dropped:
    print(f"dropped step {d['step']}: {d['reason']}")
"""),
    ("md", """
## 3. Augmentation x20

Fifteen demonstrations give ~150 actions: far too few for a network. Each action becomes
`augment_factor` samples (the original and random draws of): a rotation (0-360 degrees), flips, a
scale (0.8-1.2), a depth scale (0.8-1.2: a thicker or thinner cloth) and Gaussian noise on the cloth's
height (sigma 0.01 = 0.5 mm). One affine matrix moves the image, the mask *and* the pick and place,
so the labels stay on the same point of the cloth; a draw that would push an action out of the image
is drawn again. Every transform is really applied: look at the titles.
"""),
    ("code", """
a = labels.actions[0]
samples, redraws, _ = augment_action(a.observation.depth, a.observation.mask, a.pick, a.place,
                                     np.random.default_rng(0), AugmentConfig(factor=12, include_original=False))
augmentation_before_after(a.observation.depth, a.observation.mask, a.pick, a.place, samples)
plt.show()
print(f"{redraws} draws were redrawn because the pick or place would have left the image")
"""),
    ("md", """
## 4. Heatmaps and negative samples

The network gets the observation and a **pick channel**, a 2D Gaussian at the pick, and learns to
output the **place heatmap**, a Gaussian at the place. Both use `HEATMAP_SIGMA` = 2 px (1.25 cm on
the table, about the tracker's pick error). To make the network say *where not* to pick, half of the
samples become **negatives**: a random pick on the cloth (kept 4 px away from the demonstrated one)
with an all-zero target. These are made on the fly by `PickPlaceDataset`, not stored.
"""),
    ("code", """
negative = random_negative_pick(a.observation.mask, np.random.default_rng(1), avoid=a.pick)
heatmap_panel(a.observation.depth, a.observation.mask, a.pick, a.place, negative_pick=negative)
plt.show()
print("HEATMAP_SIGMA =", HEATMAP_SIGMA, "px; HEIGHT_RANGE =", HEIGHT_RANGE, "m")
"""),
    ("md", """
## 5. The whole dataset

`build_dataset` labels every episode, splits **by episode** (a validation episode's frames never leak
into training), augments and writes `train.npz`, `validation.npz` (plain arrays, no pickle) and a
`manifest.json` with the parameters, the counts, every dropped action and why, the snap distances
and hashes of the sources and the content. The same from the shell:
`handfold build-dataset data/episodes/*.json --out outputs/dataset`.
"""),
    ("code", """
target = Path(dataset_dir) if dataset_dir else out / "dataset"
manifest = build_dataset(files, target, config, overwrite=True, progress=True)
print(json.dumps(manifest["counts"], indent=1))
print("snap distances (64x64 px):", {k: None if v is None else round(v, 2) for k, v in manifest["snap_px"].items()})
for d in manifest["dropped"]:
    print(f"dropped {d['episode']} step {d['step']}: {d['reason']}")
"""),
    ("code", """
data = load_dataset(target)
train = data["train"]
snaps = train["action_snap_px"]
fig, ax = plt.subplots(1, 2, figsize=(10, 3))
ax[0].hist(snaps[:, 0], bins=20, alpha=0.7, label="pick"); ax[0].hist(snaps[:, 1], bins=20, alpha=0.7, label="place")
ax[0].axvline(config.max_snap_px, color="k", ls="--", label="max_snap_px (dropped beyond)")
ax[0].set_xlabel("snap distance (64x64 px)"); ax[0].legend(fontsize=7)
ax[1].hist(train["augmentation"][:, 3], bins=20, alpha=0.7, label="scale")
ax[1].hist(train["augmentation"][:, 4], bins=20, alpha=0.7, label="depth scale")
ax[1].set_xlabel("drawn factor (originals at 1)"); ax[1].legend(fontsize=7)
plt.tight_layout(); plt.show()
idx = np.random.default_rng(0).choice(len(train["pick"]), size=min(12, len(train["pick"])), replace=False)
sample_grid(train["observation"][idx].astype(np.float32), train["mask"][idx], train["pick"][idx], train["place"][idx],
            [f"sample {i}" for i in idx])
plt.show()
"""),
    ("md", """
## 6. As the network will see it

`PickPlaceDataset` (a `torch.utils.data.Dataset`) adds the heatmaps and the negatives per item, seeded
by (seed, epoch, index), so the batches are the same with any number of DataLoader workers.
"""),
    ("code", """
import torch
from handfold.dataset import PickPlaceDataset

ds = PickPlaceDataset(target, "train", negative_ratio=0.5, seed=0)
batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=16, shuffle=False)))
print({k: tuple(v.shape) for k, v in batch.items()})
print(f"negatives in this batch: {int(batch['negative'].sum())} of 16")
summary = {"dataset": str(target), "episodes": len(files), **manifest["counts"], "snap_px": manifest["snap_px"],
           "content_sha256": manifest["content_sha256"], "heatmap_sigma": HEATMAP_SIGMA}
write_json_atomic(out / "02_building_the_dataset.json", summary, indent=2)
print("wrote", target / "manifest.json", "and", out / "02_building_the_dataset.json")
"""),
]

PICK_CONDITIONED_TRAINING = [
    ("md", """
# 03 · Pick-conditioned training

The dataset of notebook 02 pairs each 64x64 observation with a demonstrated pick and place. The
paper's **PickToPlace** network learns *where to place, given a pick*: its input is the observation
plus a second channel, a Gaussian at the pick; its output is a 64x64 map of place logits. At test
time the policy tries **every** pick on the cloth and keeps the one whose place map is most confident.
This notebook:

1. builds the network: a fully-convolutional U-Net. The paper's code removed the skip connections
   (`skips=False`, kept as an option); on our data the U-Net *with* skips learned better at the same
   budget (validation error 1,209 vs 1,714 px^2 after 4,000 steps, width 8), so it is our default;
2. trains it: Adam (the paper's lr 1e-4; the short CPU runs here use 1e-3), batch 16, BCE with
   logits against a Gaussian at the place, half of each batch a **negative** (a random pick with an
   all-zero target, so the network learns that most picks lead nowhere);
3. plots the training loss and two validation figures on the validation episodes: the squared
   pixel error of the full pick-and-place choice, and how often the place given the demonstrated
   pick lands within 3 px of the demonstrated place (the best checkpoint is the one whose place
   given the pick has the lowest mean squared error);
4. shows place heatmaps for a good and a bad pick, the pick map over the whole cloth, and predicted
   vs demonstrated actions on validation observations.

Why condition the place on the pick? Because the right place depends on it: from a flat square any
of the four corners is a good pick, but each has exactly one good place, the opposite corner. A
network that predicts pick and place separately (the Pick+Place baseline, notebook 04) sees four
good places and may pair a corner with the wrong one; PickToPlace's place map for a corner has one
peak.

What we do differently from the paper's code: the pick channel uses the same `HEATMAP_SIGMA` in
training and at test time (it used 3 and 2); every mask pixel is a candidate at test time (it scored
every 2nd) and a coarse-to-fine search finds the best one at a quarter of the cost (it screens in
bfloat16 where the CPU has native units for it, and re-scores the best picks in float32); validation scores
every 2nd, as the paper; the dataset leaves out the demonstrator's touch-ups that move the cloth
less than 1.9 cm (notebook 02: with them, the policy learned to nudge); the best checkpoint is the
one whose place, given the demonstrated pick, is closest on every validation sample (the full
choice's error charges a whole corner-to-corner distance for picking another, equally good,
corner); checkpoints carry their config and load with `torch.load(weights_only=True)`; training
resumes exactly after an interruption.
"""),
    ("parameters", """
output_dir = "../outputs"
dataset_dir = None        # None: {output_dir}/dataset (notebook 02), built here from `episodes` if missing
episodes = "../data/episodes/*.json"
max_episodes = None       # when building here: only the first N episodes
validation = 5            # when building here: episodes kept for validation
augment_factor = 20       # when building here: samples per action
steps = 1500              # training steps of this notebook's run (the shipped checkpoint: see data/checkpoints)
width = 8                 # channels of the first U-Net level (8, skips: as the shipped checkpoint)
depth = 3
skips = True              # the textbook U-Net; False is the paper's network
lr = 1e-3
validate_every = 500
validation_samples = 8    # validation observations scored by the full choice at each validation (0: all)
select_on = "val_place_given_pick"  # what picks the best checkpoint (as the shipped one); or "val_error"
shipped_checkpoint = "../data/checkpoints/picktoplace.pt"  # shown next to this run's when present
seed = 0
"""),
    ("code", """
import glob
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch

from handfold.dataset import AugmentConfig, DatasetConfig, build_dataset, gaussian_heatmap, load_dataset
from handfold.io import write_json_atomic
from handfold.models import ModelConfig, PickToPlace, count_parameters, load_checkpoint
from handfold.policy import Policy
from handfold.training import TrainConfig, read_training_log, run_paths, train

out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
target = Path(dataset_dir) if dataset_dir else out / "dataset"
if not (target / "manifest.json").exists():
    files = sorted(glob.glob(episodes))[:max_episodes]
    config = DatasetConfig(validation=validation, augment=AugmentConfig(factor=augment_factor))
    build_dataset(files, target, config, overwrite=True, progress=True)
data = load_dataset(target)
print("dataset:", target, {s: len(data[s]["pick"]) for s in ("train", "validation")})
"""),
    ("md", """
## 1. The network

Two input channels (observation, pick Gaussian), one output channel (place logits), same 64x64
size in and out. The model carries its `ModelConfig`, so a checkpoint rebuilds itself.
"""),
    ("code", """
model_config = ModelConfig(architecture="picktoplace", width=width, depth=depth, skips=skips)
net = PickToPlace(model_config)
x = torch.zeros(1, 1, 64, 64)
print(model_config.to_dict())
print("parameters:", count_parameters(net), "| output:", tuple(net(x, x).shape))
"""),
    ("md", """
## 2. Training

`train` writes the best checkpoint (by `select_on`), a `last` checkpoint to resume from,
and a JSON-lines log. From the shell: `handfold train --model picktoplace --data DIR --steps N --out CKPT`.
"""),
    ("code", """
config = TrainConfig(model=model_config, steps=steps, lr=lr, validate_every=validate_every,
                     validation_samples=validation_samples, log_every=10, seed=seed, select_on=select_on)
checkpoint = out / "03_picktoplace.pt"
summary = train(data, checkpoint, config, resume=False)
print({k: summary[k] for k in ("steps", "final_loss", "best_val_error", "seconds", "device")})
log = read_training_log(run_paths(checkpoint)["log"])
losses = [(r["step"], r["loss"]) for r in log if "loss" in r]
vals = [r for r in log if "val_error" in r]
fig, ax = plt.subplots(1, 3, figsize=(14, 3))
ax[0].plot(*zip(*losses)); ax[0].set_xlabel("step"); ax[0].set_ylabel("BCE loss"); ax[0].set_yscale("log")
ax[1].plot([r["step"] for r in vals], [r["val_error"] for r in vals], "o-")
ax[1].set_xlabel("step"); ax[1].set_ylabel("full choice: squared error (px$^2$)")
ax[2].plot([r["step"] for r in vals], [r["val_place_within"] for r in vals], "o-")
ax[2].set_xlabel("step"); ax[2].set_ylabel("place given pick within 3 px"); ax[2].set_ylim(0, 1)
plt.tight_layout(); plt.show()
"""),
    ("md", """
## 3. Place maps for chosen picks, and the pick map

For a validation observation: the place probabilities for the demonstrated pick and for a pick far
from it (a good pick's map has a confident peak; a bad pick's map stays dark, which is what the
negatives taught), then the score of every pick on the cloth (its place map's maximum) and the
policy's choice. The shipped checkpoint (trained longer, `data/checkpoints/picktoplace.pt`) is used
when present.
"""),
    ("code", """
shown = Path(shipped_checkpoint)
model, ckpt = load_checkpoint(shown if shown.is_file() else checkpoint, architecture="picktoplace")
print("showing", shown if shown.is_file() else checkpoint, "| trained steps:", ckpt.get("step"))
policy = Policy(model)
val = data["validation"]
i = len(val["pick"]) // 2
obs, mask = val["observation"][i].astype(np.float32), val["mask"][i]
ys, xs = np.nonzero(mask)
far = int(np.argmax((xs - val["pick"][i][0]) ** 2 + (ys - val["pick"][i][1]) ** 2))
picks = {"demonstrated pick": val["pick"][i], "a far pick": np.array([xs[far], ys[far]])}
decision = policy.decide(obs, mask, search="exhaustive")  # every pick scored, for the pick map
fig, ax = plt.subplots(1, 4, figsize=(14, 3.6))
for a, (name, p) in zip(ax[:2], picks.items()):
    with torch.inference_mode():
        logits = model(torch.from_numpy(obs)[None, None], torch.from_numpy(gaussian_heatmap(p))[None, None])
    probability = torch.sigmoid(logits)[0, 0].numpy()
    a.imshow(obs, cmap="gray"); a.imshow(probability, alpha=0.6, cmap="magma")
    a.plot(*p, "c^"); a.set_title(f"{name}: peak {probability.max():.2f}")
ax[2].imshow(decision.pick_scores, cmap="viridis"); ax[2].plot(*decision.pick, "r^")
ax[2].set_title("pick map (each pick's place peak)")
ax[3].imshow(obs, cmap="gray"); ax[3].annotate("", decision.place, decision.pick, arrowprops=dict(color="c", arrowstyle="->"))
ax[3].annotate("", val["place"][i], val["pick"][i], arrowprops=dict(color="y", arrowstyle="->"))
ax[3].set_title(f"policy (cyan) vs demonstration (yellow)")
for a in ax: a.axis("off")
plt.tight_layout(); plt.show()
print("policy pick", decision.pick, "place", decision.place, "score", round(decision.score, 3),
      "| demonstrated", val["pick"][i], val["place"][i])
"""),
    ("md", """
Predicted (cyan) against demonstrated (yellow) actions on validation observations, from episodes
the network never saw. Expect agreement on folds (a corner to the opposite corner); for smoothing,
several picks are equally good, so a different pick is not necessarily a worse one.
"""),
    ("code", """
shown_samples = np.linspace(0, len(val["pick"]) - 1, 8).round().astype(int)
fig, ax = plt.subplots(1, len(shown_samples), figsize=(2.2 * len(shown_samples), 2.4))
errors = []
for a, k in zip(np.atleast_1d(ax), shown_samples):
    d = policy.decide(val["observation"][k].astype(np.float32), val["mask"][k])
    errors.append(float(np.sum((d.pick - val["pick"][k]) ** 2) + np.sum((d.place - val["place"][k]) ** 2)))
    a.imshow(val["observation"][k].astype(np.float32), cmap="gray")
    a.annotate("", val["place"][k], val["pick"][k], arrowprops=dict(color="y", arrowstyle="->"))
    a.annotate("", d.place, d.pick, arrowprops=dict(color="c", arrowstyle="->"))
    a.set_title(f"#{k}", fontsize=8); a.axis("off")
plt.tight_layout(); plt.show()
print("squared pixel error of these choices:", [round(e) for e in errors])
"""),
    ("code", """
result = {"checkpoint": str(checkpoint), "steps": summary["steps"], "final_loss": summary["final_loss"],
          "best_val_error": summary["best_val_error"], "model": model_config.to_dict(),
          "shown_checkpoint": str(shown if shown.is_file() else checkpoint),
          "example": {"pick": decision.pick.tolist(), "place": decision.place.tolist(), "score": decision.score},
          "validation_examples_squared_error": errors}
write_json_atomic(out / "03_pick_conditioned_training.json", result, indent=2)
print("wrote", out / "03_pick_conditioned_training.json")
"""),
]

BASELINE_COMPARISON = [
    ("md", """
# 04 · The baseline comparison: the paper's evaluation, closed-loop

Notebook 03 trained **PickToPlace**: the place is predicted *given* a pick, and the policy tries
every pick on the cloth. The paper compares it with **Pick+Place**, the same network body with two
output maps (pick, place) read off the observation alone, trained on the same data with the same
budget; a pick predicted off the cloth is moved to the nearest cloth pixel. Its place does not know
which pick was chosen. This notebook runs the paper's evaluation protocol in the cloth world and
reproduces its Tables I and II:

1. the protocol: tasks, initial configurations, metrics, seeds;
2. the runs: every method, every configuration, in parallel processes;
3. Table I from crumpled (the three configurations, and a second group from held-out crumpled
   starts), the paper's numbers beside ours, with a 95% interval on each success rate (15 episodes
   are few), and how each method smooths;
4. Table II from smooth;
5. the metrics over a successful and a failed episode (the paper's metric plot);
6. a gallery of initial and best states per method;
7. the baseline's typical failure, a pick and a place that do not correspond, next to PickToPlace's
   choice on the same observation;
8. where PickToPlace falls short: its place prediction, given the demonstrator's own picks;
9. what more demonstrations buy (a curve the paper could not afford to measure);
10. what the comparison shows about conditioning the place on the pick.

Methods: **Human** (the seeing demonstrator, the world's stand-in for the paper's person: it acts on
the camera's depth and IR frames alone, and it made the demonstrations the networks learned from),
**PickToPlace**, **Pick+Place**, and **Random** (a random pick on the cloth, a random place in the
workspace), a floor the paper left out. The privileged planner that reads the simulator's particles
can be added as the method `oracle`, for comparison.
"""),
    ("parameters", """
output_dir = "../outputs"
methods = ["human", "picktoplace", "pickplace", "random"]
tasks = ["full", "smooth", "heldout"]
configurations = [0, 1, 2]  # the full task's initial configurations (the paper: three)
runs = 5                    # full task: runs per configuration (the paper: 5); more narrows the intervals
smooth_runs = 30            # smooth task: runs of its one configuration (the paper: 5; see section 1)
heldout_runs = 20           # held-out task: crumpled starts, one seed each, that no demonstration used
steps = 15                  # actions per episode (the paper: 15)
workers = 2                 # episodes run in parallel processes
seed = 0
checkpoints = {"picktoplace": "../data/checkpoints/picktoplace.pt", "pickplace": "../data/checkpoints/pickplace.pt"}
human_pick_runs = 2         # section 8: full-task runs per configuration with the demonstrator's picks (0: skip)
dataset_dir = None          # section 8: if None, notebook 02's dataset in output_dir, built from `diagnostic_episodes` if missing
diagnostic_episodes = "../data/episodes/*.json"  # section 8: what the dataset is built from if missing
diagnostic_actions = None   # section 8: actions per split scored given their demonstrated pick (None: all)
demonstrations_curve = "../data/evaluations/demonstrations.json"  # section 9: made by benchmarks/demonstrations.py
"""),
    ("code", """
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from handfold.evaluation import (METHOD_LABELS, PAPER_RESULTS, SMOOTH_SEED, TASK_LABELS, evaluate_protocol,
                                 format_smoothing, format_table, initial_state, load_policy, protocol_document,
                                 resolve_checkpoint, smoothing_rows, table_rows)
from handfold.evaluation import figures
from handfold.io import write_json_atomic
from handfold.models import CheckpointError
from handfold.world import ClothWorld

out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
available = {}
for method in methods:
    try:
        available[method] = resolve_checkpoint(method, checkpoints.get(method))
    except CheckpointError as err:  # a learned method whose checkpoint is not there is left out, loudly
        print(f"leaving out {METHOD_LABELS[method]}: {err}")
methods = [m for m in methods if m in available]
checkpoints_used = {m: p for m, p in available.items() if p is not None}
print("methods:", [METHOD_LABELS[m] for m in methods], "| checkpoints:", checkpoints_used)
"""),
    ("md", """
## 1. The protocol

**Tasks** (the paper's "Tasks"). *Full*: start from one of three fixed crumpled configurations;
before each run a person re-creates it approximately, which here is the configuration's crumple
re-done with small variations, then a small shift and turn
(`handfold.world.evaluation_configuration`); 5 runs each, 15 steps. Each run is its own heap (not a
rigid copy of the first), so the 15 runs are 15 independent starts, three groups of near neighbours.
*Held-out*: `heldout_runs` = 20 crumpled starts, each from its own seed that no demonstration, tuning
run or benchmark used: the same task on cloths nobody chose. *Smooth initial*: start from a flat
cloth, to see folding on its own. The paper ran it 5 times; we run it `smooth_runs` = 30 times by
default. Five runs cannot tell a method that folds half the time from one that never does: 0/5 has
the 95% interval [0, 0.43]. Section 4 shows what the paper's first 5 runs alone would have said.

**An episode**: measure the start; then 15 times observe (the camera frame through the same
observation function as the dataset: workspace crop, IR mask, height above the table, 64x64),
decide, pick and place, let the cloth settle, measure. Human stops once it has folded twice.
Human sees the same noisy camera frame as the learned policies.

**Metrics** (the paper's "Metrics"), per step on the top-down cloth mask: *coverage* (mask area
over the flat cloth's) and *IoU* with the goal triangle after the best translation and rotation.
Per episode: *IoU* = the best over the steps, *ISC* = the best coverage, and *success*: the paper
judged "the triangle reached by folding the smoothed square twice, at most one minor defect" by
eye; here the stand-in `handfold.world.is_success` at the best-IoU step (IoU >= 0.80, coverage
<= 0.35, and each pair of opposite corners together, since a crumpled heap can have a triangle's
outline).

**Seeds**: an episode's seed depends on (seed, task, configuration, run), not on the method, so all
methods start from the same cloth seen through the same camera noise; the same parameters give the
same JSON, in one process or many.

The three crumpled configurations (run 0) and a smooth start, as the camera sees them:
"""),
    ("code", """
world = ClothWorld(seed=seed)
starts = [("full", c) for c in configurations] + [("smooth", 0)]
fig, ax = plt.subplots(1, len(starts), figsize=(3 * len(starts), 3))
for a, (task, c) in zip(np.atleast_1d(ax), starts):
    world.set_state(initial_state(world, task, c, 0))
    m = world.measure()
    a.imshow(world.camera.crop(world.render(noise=False).rgb))
    a.set_title(f"{task} {c + 1}: coverage {m.coverage:.2f}, IoU {m.iou:.2f}", fontsize=9)
    a.axis("off")
plt.tight_layout(); plt.show()
"""),
    ("md", """
## 2. The runs

Every method on every task, all episodes in one pool of `workers` processes (the longest, Human's,
first). From the shell, one method and task at a time:
`handfold evaluate --method picktoplace --task full --runs 5 --json OUT`.
"""),
    ("code", """
started = time.perf_counter()
results = evaluate_protocol(methods, tasks, runs={"full": runs, "smooth": smooth_runs, "heldout": heldout_runs},
                            configurations=configurations,
                            steps=steps, seed=seed, checkpoints=checkpoints_used, workers=workers, keep_images=True)
wall = time.perf_counter() - started
episodes = sum(len(e.records) for by_method in results.values() for e in by_method.values())
print(f"{episodes} episodes in {wall:.0f} s with {workers} workers")
for task, by_method in results.items():
    for method, e in by_method.items():
        low, high = e.success_interval
        print(f"{task:6s} {METHOD_LABELS[method]:12s} success {e.successes}/{len(e.records)} "
              f"[{low:.2f}, {high:.2f}]  IoU {e.iou_mean:.3f}  ISC {e.isc_mean:.3f}")
"""),
    ("md", """
## 3. Table I: from crumpled

Per configuration and the mean, as the paper's Table I: successes out of the runs (the mean row:
the mean count per configuration, as the paper prints it), our success rate with its 95% Wilson
interval, the mean best IoU and the mean ISC; the paper's numbers beside. The paper had no Random.
Every run is an independent start (the `starts` column), so the intervals count episodes.
"""),
    ("code", """
if "full" in results:
    display(Markdown(format_table(table_rows(results["full"], "full"))))
"""),
    ("md", """
The second group of Table I: the held-out crumpled starts, one episode each. The three fixed
configurations could happen to suit a method; these say whether the figures above hold on cloths
nobody picked.
"""),
    ("code", """
if "heldout" in results:
    display(Markdown(format_table(table_rows(results["heldout"], "heldout"))))
"""),
    ("md", """
Where the full task is won or lost: folding starts from a smooth cloth, so first the crumpled
cloth must be smoothed. Below, per method, the actions each episode takes before its coverage first
reaches 0.9 (all of them when it never does): the coverage they gain on average, the share that
lose more than 0.02 (a move that rumples the cloth, or a fold made too early), and how many
episodes get there. The demonstrator pulls the cloth's outline out into the gaps of a square it
fits to the mask; the learned policy has to imitate that from the few dozen smoothing moves of its
ten demonstrations.
"""),
    ("code", """
if "full" in results:
    display(Markdown(format_smoothing(smoothing_rows(results["full"]))))
    figures.plot_coverage_curves(results["full"]); plt.show()
"""),
    ("md", """
## 4. Table II: from smooth

The paper reports success and IoU only here (a smooth start has coverage ~1 already).
"""),
    ("code", """
if "smooth" in results:
    display(Markdown(format_table(table_rows(results["smooth"], "smooth"), isc=False)))
"""),
    ("md", """
What the paper's 5 runs would have reported: each method's successes in runs 0-4 against all runs.
A 5-run count can sit far from the rate that more runs reveal.
"""),
    ("code", """
if "smooth" in results:
    for method, e in results["smooth"].items():
        first = [r for r in e.records if r.run < 5]
        print(f"{METHOD_LABELS[method]:12s} runs 0-4: {sum(r.success for r in first)}/{len(first)}   "
              f"all {len(e.records)} runs: {e.successes}/{len(e.records)} ({e.success_rate:.2f})")
"""),
    ("md", """
## 5. Metrics over an episode

The paper's metric plot: a successful and a failed episode of PickToPlace from the same initial
configuration (where there is one with both; if PickToPlace never succeeded, the success shown is
Human's), the step of best IoU marked. Coverage rises while
the cloth is smoothed (the ISC is its best so far), then drops as the folds stack the layers,
while the IoU with the goal triangle climbs. The paper's failure folded before the cloth was smooth:
look for a coverage that never reached ~0.95 before it dropped.
"""),
    ("code", """
shown_method = "picktoplace" if "picktoplace" in methods else methods[0]
task = "full" if "full" in results else tasks[0]
human = results[task]["human"].records if "human" in results[task] else []
success, failure = figures.success_and_failure(results[task][shown_method].records, fallback=human)
print("success:", None if success is None else (success.configuration, success.run),
      "| failure:", None if failure is None else (failure.configuration, failure.run))
if success is not None or failure is not None:
    figures.plot_episode_metrics([success, failure]); plt.show()
"""),
    ("md", """
## 6. Gallery: start and best state per method

For each method and task, its best episode: the start and the step of best IoU.
"""),
    ("code", """
figures.plot_gallery(results); plt.show()
"""),
    ("md", """
## 7. The baseline's typical failure

On a smooth cloth every corner is a good pick and a good place, but **given** a pick only the
opposite corner is a good place. Pick+Place reads the pick off one map and the place off another,
so it can pick one corner and place on a neighbouring one; PickToPlace asks, for every pick, where
that pick should go. On each smooth start we let both choose a first action and score it by how well
the cloth matches the ideal first fold (the big triangle) after it, then show the observation
where the two differ most: the baseline's pick map and place map (top), PickToPlace's score of each
pick it tried (its search scores a coarse grid, then refines around the best) and the place map of
its chosen pick (bottom).
"""),
    ("code", """
fold_summary = None
if {"picktoplace", "pickplace"} <= set(checkpoints_used):
    policies = {m: load_policy(m, checkpoints_used[m]) for m in ("pickplace", "picktoplace")}
    smooth_states = [initial_state(world, "smooth", 0, r) for r in range(max(runs, 3))]
    examples = figures.first_fold_examples(world, smooth_states, policies)
    gaps = [ex["picktoplace"]["fold_iou"] - ex["pickplace"]["fold_iou"] for ex in examples]
    ex = examples[int(np.argmax(gaps))]
    figures.plot_correspondence(ex["observation"], ex["pickplace"]["action"].decision,
                                ex["picktoplace"]["action"].decision, ex["pickplace"]["fold_iou"],
                                ex["picktoplace"]["fold_iou"]); plt.show()
    fold_summary = {m: [float(e[m]["fold_iou"]) for e in examples] for m in policies}
    for m, values in fold_summary.items():
        print(f"{METHOD_LABELS[m]:12s} first-fold IoU on {len(values)} smooth starts: mean {np.mean(values):.3f} "
              f"(corner on the opposite corner ~0.95; on a neighbouring corner ~0.73; untouched ~0.51)")
else:
    print("needs both learned methods; left out")
"""),
    ("md", """
## 8. Where PickToPlace falls short of the paper

PickToPlace has two halves: a **place** predicted for a pick, and the **pick rule** (the pick
whose place map peaks highest). Two measurements tell which half fails, and on which moves.

**The demonstrator's pick, the network's place** (the diagnostic method `human_pick`, not one of the
paper's): in each full-task episode the demonstrator chooses its next action on the camera frame,
the network is given that pick (seen through the camera) and chooses the place. If this does no
better than PickToPlace, the pick rule is not what loses the task. From the shell:
`handfold evaluate --method human_pick --task full --runs 5 --json OUT`.
"""),
    ("code", """
from handfold.evaluation import evaluate, format_human_pick_rows, human_pick_rows

human_pick = None
if human_pick_runs and "picktoplace" in checkpoints_used and "full" in results:
    human_pick = evaluate("human_pick", "full", runs=human_pick_runs, configurations=configurations, steps=steps,
                          seed=seed, checkpoint=checkpoints_used["picktoplace"], workers=workers)
    compared = {m: results["full"][m] for m in ("human", "picktoplace") if m in results["full"]}
    compared["human_pick"] = human_pick
    display(Markdown(format_table(table_rows(compared, "full"))))
    display(Markdown(format_human_pick_rows(human_pick_rows(human_pick))))
else:
    print("left out (human_pick_runs = 0, no PickToPlace checkpoint, or no full task)")
"""),
    ("md", """
The second table compares, action by action, the network's place with the place the demonstrator
meant for the same pick on the same cloth, by phase. The demonstrator's smoothing pulls take the
outline next to the largest gap of the square it fits to the cloth's mask out across that gap; the
folds lay a corner on the opposite one. Read the last column with it: a pick the network scores near 0 is one it treats as
a negative (trained towards an empty place map), so the argmax of its map says little; the network
has learned neither that the pick is good nor where it goes.

**On the demonstrations themselves**: the same question without the closed loop. Every
demonstrated action of the dataset (its unaugmented observation), training and held-out, gets its
demonstrated pick; we measure how far the predicted place lands from the demonstrated one, and
how the pick rule sees that pick (its score, and the share of the cloth's picks scoring higher: a
share near 0 means the policy would choose it; well above 0, the network treats it as it was taught
to treat the negative picks). The phase is read off the order of the actions: a demonstration's
last two are its folds (`handfold.evaluation.diagnostics`). The split into training and held-out
actions is the checkpoint's only on the dataset it was trained on; a dataset with another content
hash is warned about.
"""),
    ("code", """
import glob

from handfold.dataset import DatasetConfig, build_dataset, load_dataset
from handfold.evaluation import WITHIN_PX, format_place_rows, place_given_pick, place_rows
place_summary = None
if "picktoplace" in checkpoints_used:
    target = Path(dataset_dir) if dataset_dir else out / "dataset"
    if not (target / "manifest.json").exists():
        build_dataset(sorted(glob.glob(diagnostic_episodes)), target, DatasetConfig(), overwrite=True, progress=True)
    counts = load_dataset(target).manifest["counts"]
    print(f"dataset {target}: {counts['train']['actions']} training and {counts['validation']['actions']} "
          "held-out actions (the shipped checkpoint was trained on notebook 02's default build)")
    place_results = place_given_pick(checkpoints_used["picktoplace"], target, limit=diagnostic_actions,
                                     pickplace=checkpoints_used.get("pickplace"))
    place_summary = place_rows(place_results)
    display(Markdown(format_place_rows(place_summary)))
    figures.plot_place_given_pick(checkpoints_used["picktoplace"], target, place_results); plt.show()
    by = {(r["split"], r["phase"]): r for r in place_summary}
    for phase in ("smooth", "fold1", "fold2"):
        if ("train", phase) in by and ("validation", phase) in by:
            t, v = by["train", phase], by["validation", phase]
            print(f"{phase:6s}: place within {WITHIN_PX:g} px of the demonstrated one: training {t['within']:.2f}, "
                  f"held out {v['within']:.2f}; median error {t['place_error_px']:.1f} -> {v['place_error_px']:.1f} px")
"""),
    ("md", """
How to read it. Training rows show what the network fitted; validation rows, demonstrations it
never saw, show what it learned. The demonstrator's places follow from what the camera shows (a
fold lays a corner on the opposite one; a smoothing pull takes the outline across the gap next to
it), so they can be learned from the depth image; a place that generalises for folds but not for
smoothing says that a few dozen pulls in ten demonstrations were too few to learn the pull from, or
that the pick's place depends on more of the image than the network takes in. A closed-loop
`human_pick` no better than PickToPlace says the same from the other side: even given the right
pick, the place is wrong, and more so on the states the policy's own moves lead to.
"""),
    ("md", """
## 9. More demonstrations

Recordings cost nothing here, so we can ask what the paper could not: does PickToPlace get better
with more demonstrations? `benchmarks/demonstrations.py` records more demonstrations with the same
seeing demonstrator (crumpled seeds 100 on, used nowhere else), tracks them with MediaPipe, and
trains one network per count on the first 5, 10, 20 and 40 of them, with one recipe (the shipped
network at 4,000 steps) and the same five held-out validation demonstrations for every point. Each
network is then scored as in section 8 (the place given the demonstrated pick) and in closed loop
on the smooth task and on held-out crumpled starts. That is a training run and two evaluations per
point, about an hour and a half on two cores, so the course ships the result and plots it here:
"""),
    ("code", """
import json

curve_path = Path(demonstrations_curve)
curve = json.loads(curve_path.read_text()) if curve_path.exists() else None
if curve is not None:
    figures.plot_demonstration_curve(curve); plt.show()
    for p in curve["points"]:
        print(f"{p['demonstrations']:3d} demonstrations ({p['train_actions']} actions, kept step {p['best_step']}): "
              + ", ".join(f"{task} {p[task]['successes']}/{p[task]['episodes']}" for task in ("smooth", "heldout") if task in p)
              + "; held-out place within 3 px: "
              + ", ".join(f"{k} {v:.2f}" for k, v in p["place_within_3px"].items()))
else:
    print(f"no curve at {curve_path}: make it with `python benchmarks/demonstrations.py --json {curve_path}`")
"""),
    ("md", """
Read it with the training budget in mind: every point trained for the same 4,000 steps, so the
network with 40 demonstrations sees each of its actions a quarter as often as the one with 10. At
one budget the count alone moves little. The 10-demonstration network has stopped improving by
then (notebook 03's curve is flat from step 4,000 on), while the 40-demonstration one, trained three
times as long, keeps getting better on the held-out demonstrations (docs/design.md, section 6):
more demonstrations help once the training is long enough to use them. On the right, each fold
phase has five held-out actions, so its share moves in steps of 0.2; on the left, ten starts a
point give wide intervals, and networks trained alike on the same data can differ by several
successes.
"""),
    ("md", """
## 10. What the comparison shows

Read the tables with their intervals: with 15 episodes a success rate of 13/15 has a 95% interval
of about [0.62, 0.96], and 2/15 about [0.04, 0.38]; two methods differ only where their intervals
barely overlap. The cell below states what this run found. Three things to look for:

- **Conditioning the place on the pick** is what the baseline lacks. Both networks see the same
  observation and were trained on the same actions for the same number of steps; the baseline's
  maps may each be right (a plausible pick, a plausible place) and the pair still wrong, which the
  first-fold comparison above measures on smooth cloths directly.
- **Smoothing versus folding**: the ISC column says how well each method smoothed; Table II
  isolates folding from a smooth start. A method that smooths well but fails Table II fails at
  correspondence, not at perception.
- **IoU alone flatters a heap**: Random reaches a sizeable IoU by crumpling the cloth into a compact
  blob whose outline matches the small triangle; success needs the corners folded together, which
  is why success, not IoU, is the headline.

To see which ingredient matters, `handfold.evaluation.ablations` trains and evaluates variants one
parameter away: no negatives, no augmentation, ground-truth instead of tracked actions, and 5 / 10
demonstrations (`handfold ablate -h`); they take a training run each,
so they are not run here.
"""),
    ("code", """
def verdict(task):
    by_method = results.get(task, {})
    if not {"picktoplace", "pickplace"} <= set(by_method):
        return f"{task}: needs both learned methods"
    ours, base = by_method["picktoplace"], by_method["pickplace"]
    (lo_o, hi_o), (lo_b, hi_b) = ours.success_interval, base.success_interval
    relation = ("above, with intervals that do not overlap" if lo_o > hi_b else
                "below, with intervals that do not overlap" if hi_o < lo_b else
                "not separable from it at this number of episodes (the intervals overlap)")
    return (f"{TASK_LABELS[task]}: PickToPlace {ours.successes}/{len(ours.records)} [{lo_o:.2f}, {hi_o:.2f}] vs "
            f"Pick+Place {base.successes}/{len(base.records)} [{lo_b:.2f}, {hi_b:.2f}]: {relation}; "
            f"IoU {ours.iou_mean:.3f} vs {base.iou_mean:.3f}")

for task in results:
    print(verdict(task))
"""),
    ("code", """
summary = protocol_document(results, {
    "parameters": {"methods": methods, "tasks": tasks, "configurations": configurations, "runs": runs,
                   "smooth_runs": smooth_runs, "heldout_runs": heldout_runs, "human_pick_runs": human_pick_runs, "diagnostic_actions": diagnostic_actions,
                   "steps": steps, "workers": workers, "seed": seed, "checkpoints": checkpoints_used},
    "wall_s": wall, "paper": PAPER_RESULTS, "first_fold_iou": fold_summary,
    "human_pick": None if human_pick is None else {k: v for k, v in human_pick.to_dict().items() if k != "records"},
    "human_pick_phases": None if human_pick is None else human_pick_rows(human_pick),
    "place_given_pick": place_summary,
    "demonstrations_curve": None if curve is None else {"path": str(curve_path), "points": curve["points"]},
    "verdicts": {task: verdict(task) for task in results}})
write_json_atomic(out / "04_baseline_comparison.json", summary)
print("wrote", out / "04_baseline_comparison.json")
"""),
]

ROBOT_DEPLOYMENT = [
    ("md", """
# 05 · Robot deployment

The last step of the paper ("Robot Execution"): the policy chooses a pick and a place *pixel*; a robot
arm has to turn them into a safe motion. The paper maps pixels to the robot's table plane "via a simple
linear transform", then runs one primitive: move above the pick, turn the wrist so the fingers close
across the action vector, move down until contact, grasp, lift, move in a straight line to above the
place, descend a little, release. The finger opening follows a heuristic: **wide (3 cm)** when the pick
is near the cloth's edge or the place lands on the cloth (folding takes every layer), **narrow (7 mm)**
otherwise (smoothing pinches the top layer only).

We have no arm, so `handfold.robot` ships a **simulated arm** that executes plans in the cloth world,
behind the same small `Robot` protocol a real arm's driver would implement. This notebook:

1. calibrates the camera to the robot: recovers the known pixel -> robot map from noisy clicks;
2. plans the primitive for the policy's first action, checks it against the workspace box and speed
   limits (a dry run), and shows it in 3D over the cloth;
3. shows a narrow and a wide grasp at the same spot of a folded cloth taking one and both layers;
4. runs the shipped PickToPlace policy on the simulated arm from a crumpled cloth, closed loop.
"""),
    ("parameters", """
seed = 0                   # the crumpled cloth, the click noise and the camera noise
steps = 15                 # the paper's episode length
calibration_grid = 5       # touch points per side of the table (grid x grid correspondences)
click_noise_px = 1.0       # standard deviation of a person's clicks, camera pixels
checkpoint = "../data/checkpoints/picktoplace.pt"
compare_world = True       # also run the policy with the world's own (ideal) pick-and-place
output_dir = "../outputs"
"""),
    ("code", """
import math
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from handfold.io import write_json_atomic
from handfold.robot import (Calibration, SimulatedArm, SimulatedCamera, UnsafePlanError, calibration_targets,
                            dry_run, exact_pixel_to_robot, execute_plan, fit_calibration, path_clearance,
                            plan_pick_and_place, run_policy, simulate_clicks)
from handfold.world import NARROW_GRASP, WIDE_GRASP, ClothWorld, crumpled, episode_success

started = time.time()
out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)

def crumpled_world(seed):
    world = ClothWorld(seed=seed)
    world.set_state(crumpled(world, seed))
    return world

world = crumpled_world(seed)
arm, camera = SimulatedArm(world), SimulatedCamera(world)
print("the table in the robot frame:", arm.pose)
print("workspace box (robot frame, m):", arm.workspace.low, "->", arm.workspace.high)
print(f"limits: {arm.workspace.max_speed} m/s, guarded descents {arm.workspace.max_contact_speed} m/s")
"""),
    ("md", """
## 1. Calibration: pixels -> robot XY

The arm touches the table at a grid of known robot positions; a person clicks the fingertip in the camera
image each time. Here the clicks are the true projections plus Gaussian noise of `click_noise_px`. For an
overhead camera the pixel -> table-plane map is affine, so `fit_calibration` fits
robot_xy = A @ (u, v, 1) by least squares (the paper's linear regression), reports each point's residual
in millimetres and refuses collinear or too few points. The touches also give the table's height in the
robot frame. Because the simulated setup knows the true map, we can check the fit against it.
"""),
    ("code", """
targets = calibration_targets(arm.pose, world.config.table, grid=calibration_grid)
clicks = simulate_clicks(world.camera, arm.pose, targets, noise_px=click_noise_px, seed=seed)
calibration = fit_calibration(clicks, targets)
calibration_path = calibration.save(out / "05_calibration.json")
assert np.array_equal(Calibration.load(calibration_path).matrix, calibration.matrix)

exact = exact_pixel_to_robot(world.camera, arm.pose)
s = np.linspace(-world.config.table.half, world.config.table.half, 41)
table_uv = world.camera.table_to_pixel(np.stack([g.ravel() for g in np.meshgrid(s, s)], axis=1))
truth = np.concatenate([table_uv, np.ones((len(table_uv), 1))], axis=1) @ exact.T
map_error = 1000 * np.linalg.norm(calibration.pixel_to_robot(table_uv) - truth, axis=1)
print(f"{len(clicks)} correspondences, {calibration.mm_per_pixel:.2f} mm per pixel, "
      f"table at z = {calibration.table_z:+.3f} m")
print("residuals (mm):", np.round(calibration.residuals_mm, 2))
print(f"residual RMS {calibration.rms_mm:.2f} mm, max {calibration.max_mm:.2f} mm  (the click noise is "
      f"{click_noise_px * calibration.mm_per_pixel:.2f} mm per axis)")
print(f"fitted map vs the true one over the table: RMS {np.sqrt(np.mean(map_error ** 2)):.2f} mm, "
      f"max {map_error.max():.2f} mm")
print("saved", calibration_path)

u0, v0, size = world.camera.workspace_crop()
frame0 = camera.capture()
fitted_uv = calibration.robot_to_pixel(targets)
fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
ax[0].imshow(world.camera.crop(frame0.rgb))
ax[0].plot(clicks[:, 0] - u0, clicks[:, 1] - v0, "y+", ms=9, label="clicked")
gain = 20
ax[0].quiver(clicks[:, 0] - u0, clicks[:, 1] - v0, gain * (fitted_uv[:, 0] - clicks[:, 0]),
             gain * (fitted_uv[:, 1] - clicks[:, 1]), color="cyan", angles="xy", scale_units="xy", scale=1,
             width=0.004, label=f"residual x{gain}")
ax[0].legend(fontsize=8, loc="lower right"); ax[0].axis("off")
ax[0].set_title("calibration touches, as the camera sees them")
ax[1].bar(range(len(clicks)), calibration.residuals_mm, color="tab:blue")
ax[1].axhline(calibration.rms_mm, color="k", ls="--", lw=0.8, label=f"RMS {calibration.rms_mm:.2f} mm")
ax[1].set_xlabel("correspondence"); ax[1].set_ylabel("residual (mm)"); ax[1].legend()
plt.tight_layout(); plt.show()
"""),
    ("md", """
The fit is exact only **on the table plane**. A point on top of the cloth is seen along a slanted ray,
so its pixel maps to a table point nearer the image centre (parallax). The paper's linear map ignores
this; the error is small next to a grasp's reach (~7 mm for a pinch):
"""),
    ("code", """
for height in (0.008, 0.03):
    for radius in (0.05, 0.15):
        top = np.array([radius, 0.0, height])
        uv = world.camera.project(top)[:2]
        error = 1000 * np.linalg.norm(calibration.pixel_to_robot(uv) - arm.pose.table_to_robot(top[:2]))
        print(f"cloth {height * 1000:4.0f} mm high, {radius * 100:4.0f} cm from below the camera: {error:4.1f} mm off")
"""),
    ("md", """
## 2. The motion primitive, planned and checked

The shipped PickToPlace policy chooses the first action on the crumpled cloth. Its pixels go through the
calibration; the depth image gives the height the carry must clear; `plan_pick_and_place` writes the
primitive as nine waypoints, each with its pose, finger opening, speed and reason, and checks every one
against the workspace box and the speed limits. A dry run prints it and moves nothing.
"""),
    ("code", """
from handfold.models import load_checkpoint
from handfold.policy import Policy

model, checkpoint_info = load_checkpoint(checkpoint, architecture="picktoplace")
policy = Policy(model)
print("policy:", checkpoint, "| trained steps:", checkpoint_info.get("step"))

action = policy.act(frame0, world.camera)
clearance = path_clearance(frame0, world.camera, action.pick_uv, action.place_uv)
plan = plan_pick_and_place(calibration.pixel_to_robot(action.pick_uv), calibration.pixel_to_robot(action.place_uv),
                           action.grasp_width, table_z=calibration.table_z, clearance=clearance,
                           workspace=arm.workspace)
print(f"pick pixel {np.round(action.pick_uv, 1)}, place pixel {np.round(action.place_uv, 1)}, "
      f"highest cloth under the carry {clearance * 1000:.0f} mm")
print(dry_run(plan, arm.workspace))
"""),
    ("md", """
Safety refuses what it should: the same pick with a place 10 cm beyond the table's edge leaves the
workspace box, and the plan is refused with the waypoint named:
"""),
    ("code", """
off_table = arm.pose.table_to_robot(np.array([0.0, 0.30]))  # 10 cm beyond the table's far edge
try:
    plan_pick_and_place(plan.pick, off_table, plan.grasp_width, table_z=calibration.table_z, workspace=arm.workspace)
except UnsafePlanError as err:
    print("refused:", err)
"""),
    ("md", """
The plan in 3D over the cloth (robot frame), executed by the simulated arm on a copy of the world: left
the policy's first action, right a fold planned from a flat cloth's corner to the opposite one. Shown:
the numbered waypoints as planned (the guarded descent aims 5 mm below the table and stops where the
fingertips touch the cloth), the fingertip path the arm took (red while it held cloth), the fingers'
closing direction at the grasp (gold, perpendicular to the action vector), and the cloth before (red)
and after (grey).
"""),
    ("code", """
def execute_on_copy(world_copy, plan):
    copy_arm = SimulatedArm(world_copy, arm.pose)
    before = copy_arm.pose.table_to_robot(world_copy.state.positions)
    contact = execute_plan(plan, copy_arm, copy_arm.workspace)
    return copy_arm, before, contact

def draw_plan(ax, copy_arm, plan, before, contact, title):
    after = copy_arm.pose.table_to_robot(copy_arm.world.state.positions)
    for points, colour, alpha in ((before, "tab:red", 0.35), (after, "tab:gray", 0.6)):
        ax.plot_trisurf(points[:, 0], points[:, 1], points[:, 2], triangles=world.faces, color=colour, alpha=alpha,
                        linewidth=0)
    wp = plan.positions
    ax.plot(*wp.T, "o--", color="tab:blue", ms=4, lw=0.8, label="planned waypoints")
    for i, p in enumerate(wp):
        ax.text(*p, str(i), fontsize=8, color="tab:blue")
    trace = copy_arm.trace_array()
    held = trace[:, 4] > 0
    ax.plot(*trace[~held, :3].T, ".", color="k", ms=1, label="fingertips, open")
    ax.plot(*trace[held, :3].T, ".", color="red", ms=1.5, label="fingertips, holding cloth")
    closing = 0.5 * plan.grasp_width * np.array([math.cos(plan.yaw), math.sin(plan.yaw), 0.0])
    ax.plot(*np.stack([contact - closing, contact + closing]).T, "-", color="gold", lw=4, label="fingers at the grasp")
    ax.set_xlabel("robot x (m)"); ax.set_ylabel("robot y (m)"); ax.set_zlabel("z (m)")
    ax.view_init(30, -125); ax.set_box_aspect((1, 1, 0.4)); ax.set_title(title, fontsize=10)

first_arm, first_before, first_contact = execute_on_copy(crumpled_world(seed), plan)
print(f"policy's action: contact {1000 * (first_contact[2] - calibration.table_z):.1f} mm above the table, "
      f"{first_arm.last_grasp.size} particles taken, {first_arm.elapsed:.1f} s of arm motion")
flat = ClothWorld(seed=seed)
corners = flat.state.positions[flat.topology.corners()[[0, 2]], :2]
corner_uv = flat.camera.table_to_pixel(corners)
fold_plan = plan_pick_and_place(calibration.pixel_to_robot(corner_uv[0]), calibration.pixel_to_robot(corner_uv[1]),
                                WIDE_GRASP, table_z=calibration.table_z, clearance=flat.config.cloth.thickness,
                                workspace=arm.workspace)
fold_arm, fold_before, fold_contact = execute_on_copy(flat, fold_plan)
print(f"fold: wrist yaw {math.degrees(fold_plan.yaw):+.0f} deg, {fold_arm.last_grasp.size} particles taken, "
      f"IoU with the goal {flat.measure().iou:.2f} (a single ideal fold scores at most 0.50)")

fig = plt.figure(figsize=(14, 6))
ax = fig.add_subplot(1, 2, 1, projection="3d")
draw_plan(ax, first_arm, plan, first_before, first_contact, "the policy's first action")
ax.legend(fontsize=7, loc="upper left")
draw_plan(fig.add_subplot(1, 2, 2, projection="3d"), fold_arm, fold_plan, fold_before, fold_contact,
          "a corner-to-corner fold")
plt.tight_layout(); plt.show()
"""),
    ("md", """
## 3. Narrow and wide grasps on a folded cloth

Fold a flat cloth in half, then grasp the double layer at the same spot with each width and pull 4 cm
towards the fold. Closing, the simulated arm takes what its opening reaches: the 7 mm pinch only the
particles of the top layer, the 3 cm grasp both layers.
"""),
    ("code", """
folded = ClothWorld(seed=seed)
folded.pick_and_place(np.array([-0.11, 0.0]), np.array([0.11, 0.0]), WIDE_GRASP)
rest_x = folded.topology.rest_xy[:, 0]
layers = {"top": rest_x < -0.005, "bottom": rest_x > 0.005}  # the folded half lies on the other one
start = folded.state.copy()
pick, place = arm.pose.table_to_robot(np.array([0.07, 0.0])), arm.pose.table_to_robot(np.array([0.03, 0.0]))
grasps = {}
for name, width in (("narrow", NARROW_GRASP), ("wide", WIDE_GRASP)):
    w = ClothWorld(seed=seed)
    w.set_state(start)
    a = SimulatedArm(w, arm.pose)
    execute_plan(plan_pick_and_place(pick, place, width, table_z=calibration.table_z, clearance=0.02,
                                     workspace=a.workspace), a, a.workspace)
    moved = np.linalg.norm(w.state.positions[:, :2] - start.positions[:, :2], axis=1)
    grasps[name] = {"width_mm": width * 1000, "taken_top": int(layers["top"][a.last_grasp].sum()),
                    "taken_bottom": int(layers["bottom"][a.last_grasp].sum()),
                    "moved_top_mm": float(1000 * moved[layers["top"]].mean()),
                    "moved_bottom_mm": float(1000 * moved[layers["bottom"]].mean()), "world": w}
    g = grasps[name]
    print(f"{name:6s} {g['width_mm']:4.0f} mm: took {g['taken_top']} top / {g['taken_bottom']} bottom particles; "
          f"mean displacement top {g['moved_top_mm']:5.1f} mm, bottom {g['moved_bottom_mm']:5.1f} mm")

fig, ax = plt.subplots(2, 3, figsize=(13, 6.5))
panels = (("folded, before", folded), ("after a narrow pinch", grasps["narrow"]["world"]),
          ("after a wide grasp", grasps["wide"]["world"]))
for k, (title, w) in enumerate(panels):
    positions = w.state.positions
    ax[0, k].imshow(w.camera.crop(w.render(noise=False).rgb)); ax[0, k].set_title(title); ax[0, k].axis("off")
    for name, colour in (("bottom", "tab:blue"), ("top", "tab:red")):
        sel = layers[name]
        ax[1, k].scatter(positions[sel, 0] * 100, positions[sel, 2] * 1000, s=3, c=colour, label=f"{name} layer")
    ax[1, k].set_xlabel("table x (cm)"); ax[1, k].set_ylabel("height (mm)"); ax[1, k].set_ylim(0, 25)
ax[1, 0].legend(fontsize=8)
plt.suptitle("side view: which layer moved"); plt.tight_layout(); plt.show()
"""),
    ("md", """
## 4. The policy on the simulated arm, closed loop

`run_policy(policy, robot, camera, steps)` is the loop a user runs: capture a frame, let the policy
choose, map the pixels through the calibration, plan, check, execute; an unsafe plan ends the episode
instead of moving the arm. From the crumpled cloth, `steps` actions, measured with the paper's metrics
(coverage, best-alignment IoU, success).
"""),
    ("code", """
loop_started = time.time()
episode = run_policy(policy, arm, camera, steps, calibration=calibration, workspace=arm.workspace,
                     measure=camera.measure)
loop_seconds = time.time() - loop_started
summary = episode.summary()
print(f"{'step':>4} {'pick (px)':>14} {'grasp':>6} {'clear':>6} {'contact':>8} {'coverage':>9} {'IoU':>6}")
for k, step in enumerate(episode.steps, start=1):
    print(f"{k:4d} {str(np.round(step.pick_uv).astype(int)):>14} {step.grasp_width * 1000:4.0f}mm "
          f"{step.clearance * 1000:4.0f}mm {(step.contact[2] - calibration.table_z) * 1000:6.1f}mm "
          f"{step.metrics.coverage:9.3f} {step.metrics.iou:6.3f}")
print(f"\\nISC {summary['isc']:.3f}, best IoU {summary['iou']:.3f} (step {summary['best_step']}), "
      f"success {summary['success']}; stopped early: {episode.stopped}")
print(f"{loop_seconds:.0f} s of computing, {arm.elapsed:.0f} s of simulated arm motion")
"""),
    ("code", """
n = len(episode.frames)
cols = min(n, 8)
rows = math.ceil(n / cols)
fig, ax = plt.subplots(rows, cols, figsize=(2.1 * cols, 2.4 * rows), squeeze=False)
history = episode.history
for k in range(rows * cols):
    a = ax[k // cols, k % cols]
    a.axis("off")
    if k >= n:
        continue
    a.imshow(world.camera.crop(episode.frames[k].rgb))
    if k < len(episode.steps):  # the action taken from this frame
        s = episode.steps[k]
        colour = "cyan" if s.grasp_width < WIDE_GRASP else "yellow"
        a.annotate("", xy=s.place_uv - (u0, v0), xytext=s.pick_uv - (u0, v0),
                   arrowprops=dict(arrowstyle="->", color=colour, lw=1.5))
    a.set_title(f"{k}: c {history[k].coverage:.2f}, IoU {history[k].iou:.2f}", fontsize=8)
plt.suptitle("the episode: each frame with the action taken from it (yellow wide, cyan narrow)"); plt.show()

fig, ax = plt.subplots(figsize=(6, 3))
ax.plot([m.coverage for m in history], "o-", label="coverage")
ax.plot([m.iou for m in history], "s-", label="IoU with goal")
ax.axhline(0.80, color="gray", ls="--", lw=0.8, label="success IoU")
ax.set_xlabel("step"); ax.set_ylim(0, 1.1); ax.legend(); plt.show()
"""),
    ("md", """
How much does the robot's execution cost? The same policy, from the same crumpled cloth, with the
world's own pick-and-place (exact table points from the depth image, an arc carry, a release just above
the surface) instead of calibration, the straight-line primitive and a guarded descent. The policy is
deterministic, so differences come from the execution (and from the camera noise it then sees); but a
closed loop diverges after the first step that lands differently, so one pair of episodes says little.
Over a few seeds neither execution was consistently better (notebook 04 evaluates the policy properly).
"""),
    ("code", """
comparison = None
if compare_world:
    ideal = crumpled_world(seed)
    ideal_history = [ideal.measure(ideal.render(noise=False))]
    for _ in range(steps):
        a = policy.act(ideal.render(), ideal.camera)
        ideal.pick_and_place(a.pick_xy, a.place_xy, a.grasp_width)
        ideal_history.append(ideal.measure())
    best, success = episode_success(ideal_history)
    comparison = {"isc": max(m.coverage for m in ideal_history), "iou": ideal_history[best].iou, "success": success,
                  "history": [m.to_dict() for m in ideal_history]}
    print(f"{'':22s} {'ISC':>6} {'IoU':>6} success")
    print(f"{'simulated arm':22s} {summary['isc']:6.3f} {summary['iou']:6.3f} {summary['success']}")
    print(f"{'world pick_and_place':22s} {comparison['isc']:6.3f} {comparison['iou']:6.3f} {comparison['success']}")
"""),
    ("md", """
On a real arm, replace `SimulatedArm` by a small class with the three `Robot` methods around its driver
(`help(handfold.robot.Robot)` says how) and `SimulatedCamera` by one whose `capture()` returns the
RealSense's depth and IR; calibrate with real touches and clicks, and start with `dry_run`. From the
shell: `handfold calibrate --out calibration.json` and
`handfold plan --pick U V --place U V --calibration calibration.json --dry-run`.

The result file `05_robot_deployment.json` holds: the calibration (residuals per point in mm, RMS, max,
its error against the true map), the first plan, the narrow/wide grasp measurements, the episode
(summary, every step's pixels, plan and metrics) and, if run, the world-execution comparison.
"""),
    ("code", """
result = {
    "parameters": {"seed": seed, "steps": steps, "calibration_grid": calibration_grid,
                   "click_noise_px": click_noise_px, "checkpoint": checkpoint},
    "calibration": {"file": str(calibration_path), "points": len(clicks),
                    "residuals_mm": calibration.residuals_mm.tolist(),
                    "rms_mm": calibration.rms_mm, "max_mm": calibration.max_mm,
                    "map_error_rms_mm": float(np.sqrt(np.mean(map_error ** 2))),
                    "map_error_max_mm": float(map_error.max()),
                    "table_z": calibration.table_z},
    "first_plan": plan.to_dict(),
    "fold_demo": {"iou": flat.measure().iou, "particles_taken": int(fold_arm.last_grasp.size)},
    "grasps": {k: {f: v for f, v in g.items() if f != "world"} for k, g in grasps.items()},
    "episode": {**summary, "history": [m.to_dict() for m in episode.history],
                "steps_detail": [s.to_dict() for s in episode.steps], "arm_motion_s": arm.elapsed,
                "compute_s": loop_seconds},
    "world_execution": comparison,
    "seconds": time.time() - started,
}
write_json_atomic(out / "05_robot_deployment.json", result, indent=2)
print("wrote", out / "05_robot_deployment.json", f"({result['seconds']:.0f} s in all)")
"""),
]

if __name__ == "__main__":
    (ROOT / "notebooks").mkdir(exist_ok=True)
    for name, cells in (("00_the_cloth_world.ipynb", CLOTH_WORLD), ("01_hand_tracking.ipynb", HAND_TRACKING),
                        ("02_building_the_dataset.ipynb", BUILDING_THE_DATASET),
                        ("03_pick_conditioned_training.ipynb", PICK_CONDITIONED_TRAINING),
                        ("04_baseline_comparison.ipynb", BASELINE_COMPARISON),
                        ("05_robot_deployment.ipynb", ROBOT_DEPLOYMENT)):
        nbformat.write(notebook(cells), ROOT / "notebooks" / name)
        print("wrote notebooks/" + name)
