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
# # 00 · The cloth world
#
# The paper learns from a person folding a 22 x 22 cm fleece on a 40 x 40 cm foam table, watched by an
# overhead RealSense L515. We have neither the cloth nor the camera, so the course runs in a **cloth
# world**: a position-based-dynamics fabric (numba), an overhead camera that renders depth, an IR-like
# intensity image and RGB, and scripted demonstrators that play the human.
#
# This notebook shows:
# 1. the camera and what it sees of a crumpled cloth (depth, IR, RGB);
# 2. the paper's metrics: coverage (ISC), IoU after best rigid alignment, success;
# 3. one demonstration from crumpled to the twice-folded triangle, as a strip of frames;
# 4. a demonstrator that acts only on what the camera shows, as a person does;
# 5. the same world as a Gymnasium environment.

# %% tags=["parameters"]
seed = 3            # which crumpled cloth to start from
max_actions = 15    # the paper's episode length
output_dir = "../outputs"

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from handfold.io import write_json_atomic
from handfold.world import ClothWorld, ScriptedDemonstrator, crumpled, episode_success
from handfold.world.figures import (plot_coverages, plot_frame_channels, plot_frame_strip, plot_goal_fit,
                                    plot_seeing_view, plot_step_metrics)

world = ClothWorld(seed=seed)
print("cloth:", world.config.cloth)
print("camera:", world.config.camera)
print("workspace crop (u0, v0, size) in camera pixels:", world.camera.workspace_crop())

# %% [markdown]
# ## 1. The camera
#
# The camera looks straight down from 0.70 m. Every conversion between pixels and the table goes
# through `world.camera`: `project`, `pixel_to_table`, `table_to_pixel`, and the uint16 depth encoding
# a recording stores (0.25 mm per unit, like the L515). A round trip:

# %%
point = np.array([0.05, -0.03, 0.012])           # metres: a point 12 mm above the table
u, v, depth = world.camera.project(point)
back = world.camera.pixel_to_table(np.array([u, v]), height=point[2])
print(f"pixel ({u:.1f}, {v:.1f}), depth {depth:.4f} m -> back to {back.round(5)}")
print("as stored:", world.camera.depth_to_uint16(np.array([depth])), "units")

# %% [markdown]
# ## 2. A crumpled cloth, as the camera sees it
#
# `crumpled(world, seed)` drags a flat cloth about, lifts it by one point and lays it down in a heap.
# Depth is shown as height above the table; the IR image makes the cloth bright and the foam dark, so
# the cloth mask is a threshold (`cloth_mask`, IR > 30, as the paper's code).

# %%
world.set_state(crumpled(world, seed))
frame = world.render()
m = world.measure(frame)
plot_frame_channels(frame, world.camera, f"crumpled (seed {seed}): coverage {m.coverage:.2f}, IoU {m.iou:.2f}")
plt.show()

# %% [markdown]
# ## 3. The metrics
#
# - **Coverage** is the mask's area over a flat cloth's; its best value over an episode is the paper's
#   intermediate smoothing coverage (ISC).
# - **IoU** compares the mask with the goal, the cloth folded twice into the small triangle, after the
#   rotation and shift that match them best (searched over the full circle and every pixel shift).
# - **Success** stands in for the paper's visual judgement: best IoU >= 0.80 with a silhouette small
#   enough (coverage <= 0.35) to be the four-layer triangle. An ideal single fold scores at most 0.5.

# %% [markdown]
# ## 4. A demonstration
#
# The privileged demonstrator (`ScriptedDemonstrator`, the *oracle*) knows where every particle is.
# It smooths by pulling a visible point of the cloth to where that very point belongs in the
# best-fitting flat square (trying a few candidates on a copy of the simulation), then folds corner to
# corner twice. It is a fine planner and a poor teacher: what it does depends on which particle is
# which, which no camera shows, so section 4b's demonstrator, which only sees, performs the shipped
# recordings and is the evaluation's Human.

# %%
demo = ScriptedDemonstrator(world, seed=seed, max_actions=max_actions)
frames, history, actions = [world.render()], [world.measure()], []  # measured noise-free, as the evaluation
while (action := demo.step()) is not None:
    frames.append(world.render())
    history.append(world.measure())
    actions.append(action)
    print(f"action {len(actions):2d} {action.phase:6s} grasp {action.grasp_width * 1000:4.0f} mm  "
          f"coverage {history[-1].coverage:.3f}  IoU {history[-1].iou:.3f}")

best, success = episode_success(history)
isc = max(h.coverage for h in history)
print(f"\nactions {len(actions)}, ISC {isc:.3f}, best IoU {history[best].iou:.3f} at step {best}, success {success}")

# %%
plot_frame_strip(frames, history, world.camera, title="the demonstration, step by step"); plt.show()
plot_step_metrics(history); plt.show()

# %% [markdown]
# The smoothed state (just before the first fold) and the final triangle, in all three channels, and
# the final mask beside the goal turned to their best alignment (what the IoU compares):

# %%
phases = [a.phase for a in actions]
before_fold = phases.index("fold1") if "fold1" in phases else len(actions)
smoothed = history[before_fold]
plot_frame_channels(frames[before_fold], world.camera, f"smoothed: coverage {smoothed.coverage:.2f}"); plt.show()
plot_frame_channels(frames[-1], world.camera, f"folded: IoU {history[-1].iou:.2f}"); plt.show()
plot_goal_fit(world, frames[-1]); plt.show()

# %% [markdown]
# ## 4b. A demonstrator that only sees
#
# A learner sees depth and IR images, not particles, so a teacher whose choices depend on particle
# identities cannot be imitated. `SeeingDemonstrator` is handed exactly what the camera gives (the
# depth and IR images of a frame, the camera model and the cloth's size) and never the world. It keeps
# in mind a square of the cloth's size fitted to the outline it sees, pulls the cloth edge into the
# largest uncovered part of that square, and folds once the cloth covers 96% of its area. Below, from
# the same crumpled start: its view (height above the table, the square it aims for, its next pull),
# then both demonstrators' coverage after each action. It performed the shipped recordings.

# %%
from handfold.world import SeeingDemonstrator, View

world.set_state(crumpled(world, seed))
seeing = SeeingDemonstrator.for_world(world, seed=seed, max_actions=max_actions)
plot_seeing_view(seeing, View.of(world.render(noise=False))); plt.show()

seen_history = [world.measure()]
while (action := seeing.step(world)) is not None:
    seen_history.append(world.measure())
    print(f"action {len(seen_history) - 1:2d} {action.phase:6s} grasp {action.grasp_width * 1000:4.0f} mm  "
          f"coverage {seen_history[-1].coverage:.3f}  IoU {seen_history[-1].iou:.3f}")
seen_best, seen_success = episode_success(seen_history)
print(f"seeing demonstrator: {len(seen_history) - 1} actions, ISC {max(h.coverage for h in seen_history):.3f}, "
      f"best IoU {seen_history[seen_best].iou:.3f}, success {seen_success}")

plot_coverages({"privileged (oracle)": history, "seeing": seen_history}); plt.show()

# %% [markdown]
# Over 50 crumpled starts no recording or evaluation uses, `benchmarks/demonstrator.py` measures how
# often each demonstrator smooths within 10 actions and folds the triangle, and how often the seeing
# demonstrator's action stays the same when the view changes in ways a camera cannot tell apart.

# %% [markdown]
# ## 5. The same world as a Gymnasium environment
#
# `handfold/ClothFold-v0` takes `[pick_u, pick_v, place_u, place_v]` in camera pixels; the grasp width
# follows the paper's heuristic. `info` carries the metrics.

# %%
import gymnasium as gym

env = gym.make("handfold/ClothFold-v0", initial_state="smooth", max_steps=15)
obs, info = env.reset(seed=seed)
print({k: v.shape for k, v in obs.items()}, {k: round(v, 3) for k, v in info.items() if isinstance(v, float)})
u0, v0, size = env.unwrapped.world.camera.workspace_crop()
obs, reward, terminated, truncated, info = env.step([u0 + size * 0.5, v0 + size * 0.5, u0 + size * 0.6, v0 + size * 0.5])
print("after one step:", {k: (round(v, 3) if isinstance(v, float) else v) for k, v in info.items()})
env.close()

# %%
out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
summary = {"seed": seed, "actions": len(actions), "isc": isc, "best_iou": history[best].iou, "success": success,
           "steps": [h.to_dict() for h in history], "episode_actions": [a.to_dict() for a in actions],
           "seeing": {"actions": len(seen_history) - 1, "isc": max(h.coverage for h in seen_history),
                      "best_iou": seen_history[seen_best].iou, "success": seen_success,
                      "steps": [h.to_dict() for h in seen_history]}}
write_json_atomic(out / "00_cloth_world.json", summary, indent=2)
print("wrote", out / "00_cloth_world.json")
