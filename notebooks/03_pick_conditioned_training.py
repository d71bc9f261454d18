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
# # 03 · Pick-conditioned training
#
# The dataset of notebook 02 pairs each 64x64 observation with a demonstrated pick and place. The
# paper's **PickToPlace** network learns *where to place, given a pick*: its input is the observation
# plus a second channel, a Gaussian at the pick; its output is a 64x64 map of place logits. At test
# time the policy tries **every** pick on the cloth and keeps the one whose place map is most confident.
# This notebook:
#
# 1. builds the network: a fully-convolutional U-Net. The paper's code removed the skip connections
#    (`skips=False`, kept as an option); on our data the U-Net *with* skips learned better at the same
#    budget (validation error 1,209 vs 1,714 px^2 after 4,000 steps, width 8), so it is our default.
#    We add a **whole-view branch** at its bottleneck (`context`): features pooled over the whole
#    image are added back at every pixel, because whether to keep smoothing or to fold is a judgement
#    on the whole cloth, which a pixel's receptive field alone does not cover;
# 2. trains it: Adam (the paper's lr 1e-4; the short CPU runs here use 1e-3), batch 16, BCE with
#    logits against a Gaussian at the place, half of each batch a **negative** (a random pick with an
#    all-zero target, so the network learns that most picks lead nowhere; half of those drawn along
#    the cloth's outline, where the demonstrated picks lie), and each fold shown `fold_repeats`
#    times per epoch: ten demonstrations hold 20 folds against about 90 smoothing pulls;
# 3. plots the training loss and two validation figures on the validation episodes: the squared
#    pixel error of the full pick-and-place choice, and how often the place given the demonstrated
#    pick lands within 3 px of the demonstrated place (the best checkpoint is the one whose place
#    given the pick has the lowest mean squared error);
# 4. shows place heatmaps for a good and a bad pick, the pick map over the whole cloth, and predicted
#    vs demonstrated actions on validation observations.
#
# Why condition the place on the pick? Because the right place depends on it: from a flat square any
# of the four corners is a good pick, but each has exactly one good place, the opposite corner. A
# network that predicts pick and place separately (the Pick+Place baseline, notebook 04) sees four
# good places and may pair a corner with the wrong one; PickToPlace's place map for a corner has one
# peak.
#
# What we do differently from the paper's code: the pick channel uses the same `HEATMAP_SIGMA` in
# training and at test time (it used 3 and 2); every mask pixel is a candidate at test time (it scored
# every 2nd) and a coarse-to-fine search finds the best one at a quarter of the cost (it screens in
# bfloat16 where the CPU has native units for it, and re-scores the best picks in float32); a pick
# scores the mean place probability of the best 9 x 9 square of its map, not the map's single
# highest pixel (the peak favours short, sharp pulls over folds, and lone spikes; on 40 held-out
# crumpled starts the window succeeded 9 times, the peak 4: docs/design.md, section 8); validation scores
# every 2nd, as the paper; the dataset leaves out the demonstrator's touch-ups that move the cloth
# less than 1.9 cm (notebook 02: with them, the policy learned to nudge); the best checkpoint is the
# one whose place, given the demonstrated pick, is closest on every validation sample (the full
# choice's error charges a whole corner-to-corner distance for picking another, equally good,
# corner); checkpoints carry their config and load with `torch.load(weights_only=True)`; training
# resumes exactly after an interruption.

# %% tags=["parameters"]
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
context = True            # the whole-view branch at the bottleneck (as the shipped checkpoint)
edge_negatives = 0.5      # share of negative picks drawn along the cloth's outline (as the shipped checkpoint)
fold_repeats = 4          # times each fold sample appears per epoch (as the shipped checkpoint)
lr = 1e-3
validate_every = 500
validation_samples = 8    # validation observations scored by the full choice at each validation (0: all)
select_on = "val_place_given_pick"  # what picks the best checkpoint (as the shipped one); or "val_error"
shipped_checkpoint = "../data/checkpoints/picktoplace.pt"  # shown next to this run's when present
seed = 0

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import torch

from handfold.dataset import AugmentConfig, DatasetConfig, gaussian_heatmap, load_or_build_dataset
from handfold.io import write_json_atomic
from handfold.models import ModelConfig, PickToPlace, count_parameters, load_checkpoint
from handfold.policy import ExhaustiveSearch, PickToPlacePolicy
from handfold.training import TrainConfig, read_training_log, run_paths, train

out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
target = Path(dataset_dir) if dataset_dir else out / "dataset"
data = load_or_build_dataset(target, episodes, DatasetConfig(validation=validation,
                                                             augment=AugmentConfig(factor=augment_factor)),
                             max_episodes=max_episodes)
print("dataset:", target, {s: len(data[s]["pick"]) for s in ("train", "validation")})

# %% [markdown]
# ## 1. The network
#
# Two input channels (observation, pick Gaussian), one output channel (place logits), same 64x64
# size in and out. The model carries its `ModelConfig`, so a checkpoint rebuilds itself.

# %%
model_config = ModelConfig(architecture="picktoplace", width=width, depth=depth, skips=skips, context=context)
net = PickToPlace(model_config)
x = torch.zeros(1, 1, 64, 64)
print(model_config.to_dict())
print("parameters:", count_parameters(net), "| output:", tuple(net(x, x).shape))

# %% [markdown]
# ## 2. Training
#
# `train` writes the best checkpoint (by `select_on`), a `last` checkpoint to resume from,
# and a JSON-lines log. From the shell: `handfold train --model picktoplace --data DIR --steps N --out CKPT`.

# %%
config = TrainConfig(model=model_config, steps=steps, lr=lr, validate_every=validate_every,
                     validation_samples=validation_samples, log_every=10, seed=seed, select_on=select_on,
                     edge_negatives=edge_negatives, fold_repeats=fold_repeats)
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

# %% [markdown]
# ## 3. Place maps for chosen picks, and the pick map
#
# For a validation observation: the place probabilities for the demonstrated pick and for a pick far
# from it (a good pick's map has a confident peak; a bad pick's map stays dark, which is what the
# negatives taught), then the score of every pick on the cloth (its place map's best mean over a
# 9 x 9 square, `handfold.policy.pick_score`) and the policy's choice. The shipped checkpoint (trained longer, `data/checkpoints/picktoplace.pt`) is used
# when present.

# %%
shown = Path(shipped_checkpoint)
model, ckpt = load_checkpoint(shown if shown.is_file() else checkpoint, architecture="picktoplace")
print("showing", shown if shown.is_file() else checkpoint, "| trained steps:", ckpt.get("step"))
policy = PickToPlacePolicy(model)
val = data["validation"]
i = len(val["pick"]) // 2
obs, mask = val["observation"][i].astype(np.float32), val["mask"][i]
ys, xs = np.nonzero(mask)
far = int(np.argmax((xs - val["pick"][i][0]) ** 2 + (ys - val["pick"][i][1]) ** 2))
picks = {"demonstrated pick": val["pick"][i], "a far pick": np.array([xs[far], ys[far]])}
decision = policy.decide(obs, mask, search=ExhaustiveSearch())  # every pick scored, for the pick map
fig, ax = plt.subplots(1, 4, figsize=(14, 3.6))
for a, (name, p) in zip(ax[:2], picks.items()):
    with torch.inference_mode():
        logits = model(torch.from_numpy(obs)[None, None], torch.from_numpy(gaussian_heatmap(p))[None, None])
    probability = torch.sigmoid(logits)[0, 0].numpy()
    a.imshow(obs, cmap="gray"); a.imshow(probability, alpha=0.6, cmap="magma")
    a.plot(*p, "c^"); a.set_title(f"{name}: peak {probability.max():.2f}")
ax[2].imshow(decision.pick_scores, cmap="viridis"); ax[2].plot(*decision.pick, "r^")
ax[2].set_title("pick map (each pick's score)")
ax[3].imshow(obs, cmap="gray"); ax[3].annotate("", decision.place, decision.pick, arrowprops=dict(color="c", arrowstyle="->"))
ax[3].annotate("", val["place"][i], val["pick"][i], arrowprops=dict(color="y", arrowstyle="->"))
ax[3].set_title(f"policy (cyan) vs demonstration (yellow)")
for a in ax: a.axis("off")
plt.tight_layout(); plt.show()
print("policy pick", decision.pick, "place", decision.place, "score", round(decision.score, 3),
      "| demonstrated", val["pick"][i], val["place"][i])

# %% [markdown]
# Predicted (cyan) against demonstrated (yellow) actions on validation observations, from episodes
# the network never saw. Expect agreement on folds (a corner to the opposite corner); for smoothing,
# several picks are equally good, so a different pick is not necessarily a worse one.

# %%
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

# %%
result = {"checkpoint": str(checkpoint), "steps": summary["steps"], "final_loss": summary["final_loss"],
          "best_val_error": summary["best_val_error"], "model": model_config.to_dict(),
          "shown_checkpoint": str(shown if shown.is_file() else checkpoint),
          "example": {"pick": decision.pick.tolist(), "place": decision.place.tolist(), "score": decision.score},
          "validation_examples_squared_error": errors}
write_json_atomic(out / "03_pick_conditioned_training.json", result, indent=2)
print("wrote", out / "03_pick_conditioned_training.json")
