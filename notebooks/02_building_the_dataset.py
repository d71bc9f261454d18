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
# # 02 · Building the dataset
#
# Notebook 01 turned a video into pick-and-place actions in camera pixels. The network of notebook 03
# wants something else: **64x64 depth observations of the cloth** with the pick and place as pixels of
# that image, many of them. This notebook builds that dataset from all 15 demonstrations:
#
# 1. the still frames tracking chose as observations, and the cloth mask from the IR image;
# 2. the 64x64 observation: workspace crop, mask, height above the table, background 0;
# 3. the labels: pick snapped onto the cloth before the action, place onto the cloth after it;
# 4. augmentation x20: rotation, flips, scale, depth scale, noise;
# 5. heatmaps and negative samples, as the network will see them;
# 6. the stored dataset (split by episode, 10 training / 5 validation) that notebook 03 reads.
#
# What the paper's code got wrong, and what `handfold.dataset` does instead:
# - its augmentation call passed arguments in the wrong order, so **scale and depth-scale
#   augmentation never ran**; here each transform is tested to change what it should;
# - it drew heatmaps with **sigma 3 in training and 2 at test time**; here one constant,
#   `HEATMAP_SIGMA`, serves both;
# - depth was min-max normalised per image, which hides how thick the cloth is; here the observation
#   is the **height above the table over a fixed 5 cm range**, so two layers read twice one layer;
# - actions whose pick or place needed a long snap onto the mask were trained on silently; here they
#   are **dropped with a reason**, and every snap distance is reported.

# %% tags=["parameters"]
episodes = "../data/episodes/*.json"   # tracked episodes (`handfold track`); a glob or a list of files
recordings = "../data/recordings"      # used to (re-)track when no episode files are found
retrack = False          # True: run the hand tracker over every recording again (~10 s each)
max_episodes = None      # use only the first N episodes (None: all 15)
validation = 5           # episodes kept for validation (the last by name), as the paper
augment_factor = 20      # samples per action, the original included (the paper: x20)
output_dir = "../outputs"
dataset_dir = None       # None: {output_dir}/dataset, where notebook 03 reads it

# %%
import glob
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from handfold.dataset import (HEATMAP_SIGMA, HEIGHT_RANGE, AugmentConfig, DatasetConfig, ObservationGeometry,
                              augment_action, build_dataset, label_episode, load_dataset, random_negative_pick,
                              resolve_recording)
from handfold.dataset.visuals import augmentation_before_after, heatmap_panel, sample_grid
from handfold.io import write_json_atomic
from handfold.recording import open_recording
from handfold.tracking import Episode, track_recordings

out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
files = sorted(glob.glob(episodes)) if isinstance(episodes, str) else [str(f) for f in episodes]
if retrack or not files:
    # no tracked episodes yet (or asked to): track every recording, as notebook 01 did for one
    folders = sorted(p for p in Path(recordings).glob("episode_*") if p.is_dir())[:max_episodes]
    files = [str(f) for f in track_recordings(folders, out / "episodes")]
files = files[:max_episodes]
print(f"{len(files)} tracked episodes:", [Path(f).stem for f in files])

# %% [markdown]
# ## 1. Observation frames and the IR mask
#
# Tracking chose, for every action, a still frame without the hand before it and one after it. The
# recording's depth stream runs at a third of the colour rate, so the observation uses the depth frame
# nearest that frame *within the same still interval* (and the IR frame taken with it). The cloth is
# masked by a threshold on the IR image (IR > 30, as the paper): the fleece reflects far more infrared
# than the foam table, whatever its colour.

# %%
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

# %% [markdown]
# ## 2. The 64x64 observation and its labels
#
# `observe(depth, ir, geometry)` is the one function that makes an observation, here from a recording
# and in notebook 04 from the cloth world's camera (640x480: the geometry, crop and camera height, makes
# both agree). The mask is resized by nearest neighbour and the height by averaging over cloth pixels
# only, so the cloth's edge is not darkened by the table. Height is divided by a fixed
# `HEIGHT_RANGE` = 5 cm, so one layer of the 8 mm fleece reads ~0.16 everywhere.
#
# The tracked pick and place (camera pixels) map into the 64x64 image and snap onto the cloth: the
# pick to the nearest pixel of the *eroded* mask before the action, the place to the eroded mask
# *after* it (where the held point ended up), as the paper's code. The hollow circle is where tracking
# put the point; the arrow starts where it was snapped to.

# %%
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

# %% [markdown]
# ## 3. Augmentation x20
#
# Fifteen demonstrations give 168 usable tracked actions (170 demonstrated): far too few for a network. Each action becomes
# `augment_factor` samples (the original and random draws of): a rotation (0-360 degrees), flips, a
# scale (0.8-1.2), a depth scale (0.8-1.2: a thicker or thinner cloth) and Gaussian noise on the cloth's
# height (sigma 0.01 = 0.5 mm). One affine matrix moves the image, the mask *and* the pick and place,
# so the labels stay on the same point of the cloth; a draw that would push an action out of the image
# is drawn again. Every transform is really applied: look at the titles.

# %%
a = labels.actions[0]
samples, redraws, _ = augment_action(a.observation.depth, a.observation.mask, a.pick, a.place,
                                     np.random.default_rng(0), AugmentConfig(factor=12, include_original=False))
augmentation_before_after(a.observation.depth, a.observation.mask, a.pick, a.place, samples)
plt.show()
print(f"{redraws} draws were redrawn because the pick or place would have left the image")

# %% [markdown]
# ## 4. Heatmaps and negative samples
#
# The network gets the observation and a **pick channel**, a 2D Gaussian at the pick, and learns to
# output the **place heatmap**, a Gaussian at the place. Both use `HEATMAP_SIGMA` = 2 px (1.25 cm on
# the table, about the tracker's pick error). To make the network say *where not* to pick, half of the
# samples become **negatives**: a random pick on the cloth (kept 4 px away from the demonstrated one)
# with an all-zero target. These are made on the fly by `PickPlaceDataset`, not stored.

# %%
negative = random_negative_pick(a.observation.mask, np.random.default_rng(1), avoid=a.pick)
heatmap_panel(a.observation.depth, a.observation.mask, a.pick, a.place, negative_pick=negative)
plt.show()
print("HEATMAP_SIGMA =", HEATMAP_SIGMA, "px; HEIGHT_RANGE =", HEIGHT_RANGE, "m")

# %% [markdown]
# ## 5. The whole dataset
#
# `build_dataset` labels every episode, splits **by episode** (a validation episode's frames never leak
# into training), augments and writes `train.npz`, `validation.npz` (plain arrays, no pickle) and a
# `manifest.json` with the parameters, the counts, every dropped action and why, the snap distances
# and hashes of the sources and the content. The same from the shell:
# `handfold build-dataset data/episodes/*.json --out outputs/dataset`.

# %%
target = Path(dataset_dir) if dataset_dir else out / "dataset"
manifest = build_dataset(files, target, config, overwrite=True, progress=True)
print(json.dumps(manifest["counts"], indent=1))
print("snap distances (64x64 px):", {k: None if v is None else round(v, 2) for k, v in manifest["snap_px"].items()})
for d in manifest["dropped"]:
    print(f"dropped {d['episode']} step {d['step']}: {d['reason']}")

# %%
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

# %% [markdown]
# ## 6. As the network will see it
#
# `PickPlaceDataset` (a `torch.utils.data.Dataset`) adds the heatmaps and the negatives per item, seeded
# by (seed, epoch, index), so the batches are the same with any number of DataLoader workers.

# %%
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
