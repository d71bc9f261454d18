"""Figures of the cloth world (matplotlib, imported on first use; no torch): what the camera sees, an
episode frame by frame, the paper's metrics per step, the goal fit and the seeing demonstrator's view.

Notebook 00 draws the world with these and notebook 05 the robot's episode, so both show a step's
metrics the same way. Each function draws and returns the matplotlib Figure; nothing is shown.

- `plot_frame_channels`: one frame's RGB, height above the table, IR and cloth mask (IR > 30);
- `plot_frame_strip`: an episode's frames with each step's coverage and IoU, optionally with the
  pick -> place arrow of the action taken from each frame;
- `plot_step_metrics`: coverage and IoU per step, the success IoU dashed;
- `plot_coverages`: several episodes' coverage per step on one axis (e.g. two demonstrators);
- `plot_goal_fit`: a frame's metric mask next to the goal turned to its best alignment;
- `plot_seeing_view`: the seeing demonstrator's top-down height, its target square and next pull.
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from .camera import Camera, Frame, cloth_mask
from .metrics import SUCCESS_IOU, best_iou, rasterize

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .seeing import SeeingDemonstrator, View
    from .world import ClothWorld, Metrics

#: An arrow drawn over a frame: pick and place in camera pixels (u, v), and its colour.
Arrow = tuple[np.ndarray, np.ndarray, str]


def plot_frame_channels(frame: Frame, camera: Camera, title: str | None = None) -> "Figure":
    """The four things a frame holds for the workspace, side by side: RGB, the height above the table
    (mm, from the depth image), the IR intensity and the cloth mask a threshold of it gives (IR > 30).
    Why: the learner sees depth and the mask, a person the RGB; this shows they are one cloth."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 4, figsize=(15, 3.8))
    height_mm = camera.crop(camera.height_from_depth(frame.depth)) * 1000
    ax[0].imshow(camera.crop(frame.rgb))
    ax[0].set_title("RGB")
    im = ax[1].imshow(height_mm, cmap="viridis", vmin=0, vmax=max(10, np.nanpercentile(height_mm, 99.5)))
    ax[1].set_title("height above table (mm)")
    fig.colorbar(im, ax=ax[1], fraction=0.046)
    ax[2].imshow(camera.crop(frame.ir), cmap="gray")
    ax[2].set_title("IR intensity")
    ax[3].imshow(camera.crop(cloth_mask(frame.ir)), cmap="gray")
    ax[3].set_title("mask: IR > 30")
    for a in ax:
        a.axis("off")
    if title:
        fig.suptitle(title)
    return fig


def plot_frame_strip(frames: Sequence[Frame], history: Sequence["Metrics | None"], camera: Camera,
                     arrows: Sequence[Arrow | None] | None = None, cols: int | None = None,
                     title: str | None = None) -> "Figure":
    """An episode frame by frame: each frame's workspace RGB titled with its step, coverage and IoU
    (`history[k]` belongs to `frames[k]`; None: not measured), in rows of `cols` (default: one row). `arrows[k]`, if
    given, is the action taken from frame k, drawn from its pick to its place (camera pixels).
    Why: the numbers of an episode mean little without the cloth they were measured on."""
    import matplotlib.pyplot as plt

    n = len(frames)
    if n == 0 or len(history) != n:
        raise ValueError(f"need one metrics entry per frame, got {n} frames and {len(history)} metrics")
    cols = n if cols is None else max(1, min(int(cols), n))
    rows = math.ceil(n / cols)
    u0, v0, _ = camera.workspace_crop()
    fig, axes = plt.subplots(rows, cols, figsize=(2.1 * cols, 2.4 * rows), squeeze=False)
    for k in range(rows * cols):
        a = axes[k // cols, k % cols]
        a.axis("off")
        if k >= n:
            continue
        a.imshow(camera.crop(frames[k].rgb))
        arrow = arrows[k] if arrows is not None and k < len(arrows) else None
        if arrow is not None:
            pick, place, colour = arrow
            a.annotate("", xy=tuple(np.asarray(place, float) - (u0, v0)),
                       xytext=tuple(np.asarray(pick, float) - (u0, v0)),
                       arrowprops=dict(arrowstyle="->", color=colour, lw=1.5))
        m = history[k]
        a.set_title(f"{k}" if m is None else f"{k}: c {m.coverage:.2f}\nIoU {m.iou:.2f}", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def plot_step_metrics(history: Sequence["Metrics"], ax: "Axes | None" = None, success_iou: float = SUCCESS_IOU,
                      title: str | None = None) -> "Figure":
    """Coverage and IoU with the goal after each step of one episode (step 0: before any action),
    the success IoU dashed. Why: smoothing shows as coverage rising towards 1, folding as coverage
    halving while the IoU climbs towards the line. Draws on `ax` if given, else on a new figure."""
    import matplotlib.pyplot as plt

    if not len(history):
        raise ValueError("no steps to plot")
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 3))
    ax.plot([m.coverage for m in history], "o-", label="coverage")
    ax.plot([m.iou for m in history], "s-", label="IoU with goal")
    ax.axhline(success_iou, color="gray", ls="--", lw=0.8, label="success IoU")
    ax.set_xlabel("step")
    ax.set_ylim(0, 1.1)
    ax.legend()
    if title:
        ax.set_title(title)
    return ax.figure


def plot_coverages(histories: Mapping[str, Sequence["Metrics"]], ax: "Axes | None" = None) -> "Figure":
    """Coverage after each action of several episodes, one labelled line each (e.g. two demonstrators
    from the same crumpled start). Why: how fast each one smooths is the slope of its line."""
    import matplotlib.pyplot as plt

    if not histories:
        raise ValueError("no episode to plot")
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 3))
    for (label, history), marker in zip(histories.items(), ("o-", "s-", "^-", "v-", "d-", "x-") * len(histories)):
        ax.plot([m.coverage for m in history], marker, label=label)
    ax.set_xlabel("actions")
    ax.set_ylabel("coverage")
    ax.set_ylim(0, 1.05)
    ax.legend()
    return ax.figure


def plot_goal_fit(world: "ClothWorld", frame: Frame) -> "Figure":
    """The frame's metric mask beside the goal (the twice-folded triangle) turned by the angle of
    their best alignment, titled with that angle and the IoU. Why: the IoU is measured after the best
    rotation and shift, and seeing the two side by side shows what it compares."""
    import matplotlib.pyplot as plt

    mask = world.metric_mask(frame)
    fit = best_iou(mask, world.goal, world.metric_pixel_size)
    goal = rasterize(world.goal, mask.shape, world.metric_pixel_size, fit.angle)
    fig, ax = plt.subplots(1, 2, figsize=(7, 3.5))
    ax[0].imshow(mask, cmap="gray")
    ax[0].set_title("final mask")
    ax[1].imshow(goal, cmap="gray")
    ax[1].set_title(f"goal at {np.degrees(fit.angle):.0f} deg (IoU {fit.iou:.2f})")
    for a in ax:
        a.axis("off")
    return fig


def plot_seeing_view(demonstrator: "SeeingDemonstrator", view: "View") -> "Figure":
    """What the seeing demonstrator makes of one view: the cloth's height on its top-down table grid
    (mm), the square of the cloth's size it aims to fill (white) and its next pull (red arrow, pick to
    place, table metres). It decides on a copy, so `demonstrator` is left as it was.
    Why: this demonstrator acts on the camera alone; its view is all a learner could imitate."""
    import matplotlib.pyplot as plt

    mine = copy.deepcopy(demonstrator)
    _, height = mine.grid.read(view)
    action = mine.decide(view)
    half = mine.grid.half
    fig, ax = plt.subplots(figsize=(4, 4))
    ax.imshow(height * 1000, origin="lower", extent=[-half, half, -half, half], cmap="viridis")
    if mine.square is not None:
        corners = mine.square.corners(mine.width, mine.length)
        square = np.vstack([corners, corners[:1]])
        ax.plot(square[:, 0], square[:, 1], "w-", lw=1, label="target square")
    if action is not None:
        ax.annotate("", tuple(action.place), tuple(action.pick), arrowprops=dict(arrowstyle="->", color="r", lw=2))
    ax.set_title("what it sees: height (mm), its next pull")
    if mine.square is not None:
        ax.legend(loc="lower left", fontsize=7)
    return fig
