"""Figures of the dataset for the notebook: sample grids with pick -> place arrows, augmentation
before and after, heatmaps. Each function draws and returns the matplotlib Figure; nothing is shown."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .heatmaps import HEATMAP_SIGMA, gaussian_heatmap


def _imshow_observation(ax, depth, mask=None, title: str | None = None) -> None:
    ax.imshow(depth, cmap="viridis", vmin=0.0, vmax=0.8, interpolation="nearest")  # fixed: 0.8 = 4 cm
    if mask is not None:
        ax.contour(np.asarray(mask, float), levels=[0.5], colors="white", linewidths=0.6)
    if title:
        ax.set_title(title, fontsize=8)
    ax.set_axis_off()


def _arrow(ax, pick, place, color: str = "red") -> None:
    ax.annotate("", xy=tuple(place), xytext=tuple(pick),
                arrowprops=dict(arrowstyle="->", color=color, lw=1.6))
    ax.plot(*pick, "o", color="yellow", ms=4, mec="k", mew=0.5)
    ax.plot(*place, "x", color=color, ms=5)


def sample_grid(observations, masks, picks, places, titles: Sequence[str] | None = None, cols: int = 6):
    """A grid of observations with their mask outline (white) and pick (yellow) -> place (red) arrow."""
    import matplotlib.pyplot as plt

    n = len(observations)
    rows = max(1, -(-n // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(1.9 * cols, 2.0 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for k, ax in enumerate(axes.ravel()[:n]):
        _imshow_observation(ax, observations[k], masks[k], titles[k] if titles else None)
        _arrow(ax, picks[k], places[k])
    fig.tight_layout()
    return fig


def augmentation_before_after(depth, mask, pick, place, samples, cols: int = 6):
    """The original observation, then augmented versions of it (`AugmentedSample`s) with their labels."""
    import matplotlib.pyplot as plt

    shown = list(samples)[: cols * 2 - 1]
    rows = max(1, -(-(len(shown) + 1) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(1.9 * cols, 2.4 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    flat = axes.ravel()
    _imshow_observation(flat[0], depth, mask, "original")
    _arrow(flat[0], pick, place)
    for ax, s in zip(flat[1:], shown):
        t = s.transform
        flips = ("x" if t.flip_x else "") + ("y" if t.flip_y else "")
        _imshow_observation(ax, s.depth, s.mask, f"rot {t.rotation_deg:.0f} flip {flips or '-'}\n"
                                                 f"scale {t.scale:.2f} depth x{t.depth_scale:.2f}")
        _arrow(ax, s.pick, s.place)
    fig.tight_layout()
    return fig


def heatmap_panel(observation, mask, pick, place, negative_pick=None, sigma: float = HEATMAP_SIGMA):
    """What the network gets and learns: observation, pick channel, place target; and a negative."""
    import matplotlib.pyplot as plt

    size = observation.shape[0]
    cols = 3 if negative_pick is None else 5
    fig, axes = plt.subplots(1, cols, figsize=(2.6 * cols, 2.7))
    _imshow_observation(axes[0], observation, mask, "observation")
    axes[1].imshow(gaussian_heatmap(pick, size, sigma), cmap="magma", vmin=0, vmax=1)
    axes[1].set_title(f"pick channel (sigma {sigma:g} px)", fontsize=8)
    axes[2].imshow(gaussian_heatmap(place, size, sigma), cmap="magma", vmin=0, vmax=1)
    axes[2].set_title("place target", fontsize=8)
    if negative_pick is not None:
        axes[3].imshow(gaussian_heatmap(negative_pick, size, sigma), cmap="magma", vmin=0, vmax=1)
        axes[3].contour(np.asarray(mask, float), levels=[0.5], colors="white", linewidths=0.6)
        axes[3].set_title("negative: random pick on the mask", fontsize=8)
        axes[4].imshow(np.zeros((size, size)), cmap="magma", vmin=0, vmax=1)
        axes[4].set_title("its target: all zeros", fontsize=8)
    for ax in axes:
        ax.set_axis_off()
    fig.tight_layout()
    return fig
