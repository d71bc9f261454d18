"""Write the course notebooks from their cell sources (kept here so diffs stay readable).

    python tools/make_notebooks.py
"""

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

ROOT = Path(__file__).resolve().parents[1]


def notebook(cells):
    nb = new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    out = []
    for kind, src in cells:
        if kind == "md":
            out.append(new_markdown_cell(src.strip()))
        else:
            cell = new_code_cell(src.strip())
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
intensity image and RGB, and a scripted demonstrator that plays the human.

This notebook shows:
1. the camera and what it sees of a crumpled cloth (depth, IR, RGB);
2. the paper's metrics: coverage (ISC), IoU after best rigid alignment, success;
3. one demonstration from crumpled to the twice-folded triangle, as a strip of frames;
4. the same world as a Gymnasium environment.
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

The scripted demonstrator knows where every particle is. It smooths by pulling a visible point of the
cloth to where it belongs in the best-fitting flat square (trying a few candidates on a copy of the
cloth, as a person judges by eye), then folds corner to corner twice.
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
           "steps": [h.to_dict() for h in history], "episode_actions": [a.to_dict() for a in actions]}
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
skipped: nothing is there to find.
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

1. builds the network (a fully-convolutional U-Net; the paper's code removed its skip connections,
   `skips=False`, which we keep as the default and make an option);
2. trains it: Adam lr 1e-4 (the paper's; the short CPU runs here use 1e-3), batch 16, BCE with
   logits against a Gaussian at the place, half of each batch a **negative** (a random pick with an
   all-zero target, so the network learns that most picks lead nowhere);
3. plots the training loss and the validation error (the squared pixel error of the full
   pick-and-place choice, on validation episodes);
4. shows place heatmaps for chosen picks and the pick map over the whole cloth.

What we do differently from the paper's code: the pick channel uses the same `HEATMAP_SIGMA` in
training and at test time (it used 3 and 2); every mask pixel is scored at test time (it scored
every 2nd; validation here does that, as the paper); checkpoints carry their config and load with
`torch.load(weights_only=True)`; training resumes exactly after an interruption.
"""),
    ("parameters", """
output_dir = "../outputs"
dataset_dir = None        # None: {output_dir}/dataset (notebook 02), built here from `episodes` if missing
episodes = "../data/episodes/*.json"
max_episodes = None       # when building here: only the first N episodes
validation = 5            # when building here: episodes kept for validation
augment_factor = 20       # when building here: samples per action
steps = 3000              # training steps of this notebook's run (the paper: 500k on a GPU)
width = 4                 # channels of the first U-Net level (4: ~28k parameters, as the shipped checkpoint)
depth = 3
lr = 1e-3
validate_every = 500
validation_samples = 8    # validation observations scored at each validation (0: all)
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

from handfold.dataset import AugmentConfig, DatasetConfig, build_dataset, load_dataset
from handfold.io import write_json_atomic
from handfold.models import ModelConfig, PickToPlace, count_parameters, load_checkpoint
from handfold.policy import Policy
from handfold.training import TrainConfig, run_paths, train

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
model_config = ModelConfig(architecture="picktoplace", width=width, depth=depth, skips=False)
net = PickToPlace(model_config)
x = torch.zeros(1, 1, 64, 64)
print(model_config.to_dict())
print("parameters:", count_parameters(net), "| output:", tuple(net(x, x).shape))
"""),
    ("md", """
## 2. Training

`train` writes the best checkpoint (lowest validation error), a `last` checkpoint to resume from,
and a JSON-lines log. From the shell: `handfold train --model picktoplace --data DIR --steps N --out CKPT`.
"""),
    ("code", """
config = TrainConfig(model=model_config, steps=steps, lr=lr, validate_every=validate_every,
                     validation_samples=validation_samples, log_every=10, seed=seed)
checkpoint = out / "03_picktoplace.pt"
summary = train(data, checkpoint, config, resume=False)
print({k: summary[k] for k in ("steps", "final_loss", "best_val_error", "seconds", "device")})
log = [json.loads(line) for line in run_paths(checkpoint)["log"].read_text().splitlines()]
losses = [(r["step"], r["loss"]) for r in log if "loss" in r]
vals = [(r["step"], r["val_error"]) for r in log if "val_error" in r]
fig, ax = plt.subplots(1, 2, figsize=(10, 3))
ax[0].plot(*zip(*losses)); ax[0].set_xlabel("step"); ax[0].set_ylabel("BCE loss"); ax[0].set_yscale("log")
ax[1].plot(*zip(*vals), "o-"); ax[1].set_xlabel("step"); ax[1].set_ylabel("val. squared error (px$^2$)")
plt.tight_layout(); plt.show()
"""),
    ("md", """
## 3. Place maps for chosen picks, and the pick map

For a validation observation: the place probabilities for the demonstrated pick and for two other
picks, then the score of every pick on the cloth (its place map's maximum) and the policy's choice.
The shipped checkpoint (trained longer, `data/checkpoints/picktoplace.pt`) is used when present.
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
picks = [val["pick"][i], np.array([xs[0], ys[0]]), np.array([xs[-1], ys[-1]])]
fig, ax = plt.subplots(1, 5, figsize=(17, 3.4))
for a, p in zip(ax[:3], picks):
    with torch.inference_mode():
        from handfold.dataset import gaussian_heatmap
        logits = model(torch.from_numpy(obs)[None, None], torch.from_numpy(gaussian_heatmap(p))[None, None])
    a.imshow(obs, cmap="gray"); a.imshow(torch.sigmoid(logits)[0, 0].numpy(), alpha=0.6, cmap="magma")
    a.plot(*p, "c^"); a.set_title(f"pick {tuple(int(v) for v in p)}")
decision = policy.decide(obs, mask)
ax[3].imshow(decision.pick_scores, cmap="viridis"); ax[3].plot(*decision.pick, "r^"); ax[3].set_title("pick scores")
ax[4].imshow(obs, cmap="gray"); ax[4].plot(*decision.pick, "c^", label="policy pick")
ax[4].plot(*decision.place, "co", label="policy place")
ax[4].plot(*val["pick"][i], "y^", label="demo pick"); ax[4].plot(*val["place"][i], "yo", label="demo place")
ax[4].legend(fontsize=6); ax[4].set_title(f"score {decision.score:.2f}")
for a in ax: a.axis("off")
plt.tight_layout(); plt.show()
print("policy pick", decision.pick, "place", decision.place, "| demonstrated", val["pick"][i], val["place"][i])
"""),
    ("code", """
result = {"checkpoint": str(checkpoint), "steps": summary["steps"], "final_loss": summary["final_loss"],
          "best_val_error": summary["best_val_error"], "model": model_config.to_dict(),
          "shown_checkpoint": str(shown if shown.is_file() else checkpoint),
          "example": {"pick": decision.pick.tolist(), "place": decision.place.tolist(), "score": decision.score}}
write_json_atomic(out / "03_pick_conditioned_training.json", result, indent=2)
print("wrote", out / "03_pick_conditioned_training.json")
"""),
]

if __name__ == "__main__":
    (ROOT / "notebooks").mkdir(exist_ok=True)
    for name, cells in (("00_the_cloth_world.ipynb", CLOTH_WORLD), ("01_hand_tracking.ipynb", HAND_TRACKING),
                        ("02_building_the_dataset.ipynb", BUILDING_THE_DATASET),
                        ("03_pick_conditioned_training.ipynb", PICK_CONDITIONED_TRAINING)):
        nbformat.write(notebook(cells), ROOT / "notebooks" / name)
        print("wrote notebooks/" + name)
