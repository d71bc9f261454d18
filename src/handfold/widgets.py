"""Notebook views of a demonstration: landmarks on a frame, the pinch signal, and a frame scrubber.

`FrameScrubber` is an ipywidgets slider over a recording's frames. For the chosen frame it shows
the image with MediaPipe's 21 landmarks and the extracted pick/place points, and beside it the
pinch signal over the whole video with the current frame marked, the two thresholds drawn, grasps
shaded and still (observation) intervals marked. The drawing functions work without widgets too,
for static figures.
"""

from __future__ import annotations

import numpy as np

from .tracking import Episode, HandTrack, TrackerConfig, pinch_signal

#: The 21-landmark hand skeleton: wrist, thumb, index, middle, ring, little.
HAND_EDGES = ((0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10), (10, 11),
              (11, 12), (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (0, 17), (17, 18), (18, 19), (19, 20))


def draw_frame(ax, frame: np.ndarray, landmarks: np.ndarray | None = None, episode: Episode | None = None,
               title: str | None = None) -> None:
    """An RGB frame with the hand skeleton and, if given, every extracted pick (o) and place (x)."""
    ax.imshow(frame)
    if landmarks is not None and not np.isnan(landmarks[0, 0]):
        for a, b in HAND_EDGES:
            ax.plot(landmarks[[a, b], 0], landmarks[[a, b], 1], "-", color="white", lw=1.2, alpha=0.9)
        ax.scatter(landmarks[:, 0], landmarks[:, 1], s=10, c="cyan", zorder=3)
        ax.scatter(landmarks[[4, 8], 0], landmarks[[4, 8], 1], s=28, c="yellow", edgecolors="k", zorder=4)
    if episode is not None:
        for i, s in enumerate(episode.steps, start=1):
            ax.annotate("", xy=s.place, xytext=s.pick, arrowprops=dict(arrowstyle="->", color="lime", lw=1.2))
            ax.plot(*s.pick, "o", color="lime", ms=4)
            ax.text(s.pick[0] + 3, s.pick[1] - 3, str(i), color="lime", fontsize=7)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)


def draw_signal(ax, track: HandTrack, config: TrackerConfig | None = None, episode: Episode | None = None,
                current: int | None = None, fps: float | None = None) -> None:
    """The pinch signal over time with thresholds, grasps (shaded), still intervals and a frame marker."""
    config = config or TrackerConfig()
    signal = pinch_signal(track, config)
    x = np.arange(len(signal)) / fps if fps else np.arange(len(signal))
    ax.plot(x, signal, color="C0", lw=1.0, label="pinch signal")
    grasp, release = config.thresholds
    ax.axhline(grasp, color="C3", ls="--", lw=0.8, label=f"grasp < {grasp:g}")
    ax.axhline(release, color="C2", ls="--", lw=0.8, label=f"release > {release:g}")
    scale = x[1] - x[0] if len(x) > 1 else 1.0
    if episode is not None:
        for s in episode.steps:
            ax.axvspan(s.grasp_frame * scale, s.release_frame * scale, color="C1", alpha=0.25)
        for a, b in episode.still_intervals:
            ax.axvspan(a * scale, b * scale, ymin=0, ymax=0.04, color="k", alpha=0.6)
    if current is not None:
        ax.axvline(current * scale, color="k", lw=1.0)
    ax.set_xlabel("time (s)" if fps else "frame")
    ax.set_ylabel("tip distance / hand size" if config.mode == "normalized" else "tip distance (px @640)")
    ax.legend(loc="upper right", fontsize=7)


def plot_copy_check(frame: np.ndarray, reference: Episode, copy: Episode, copy_depth: np.ndarray,
                    original_depth: np.ndarray, title: str = "imported"):
    """Three panels for a recording and its copy through another format (a RealSense SDK file, say):
    the actions tracked on each over one frame (the original's arrows yellow; the copy's picks x and
    places + cyan), the copy's depth (metres), and the copy's depth minus the original's (mm).
    Returns the matplotlib figure."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    axes[0].imshow(frame)
    for s in reference.steps:
        axes[0].annotate("", xy=s.place, xytext=s.pick, arrowprops=dict(arrowstyle="->", color="yellow", lw=1.5))
    for s in copy.steps:
        axes[0].plot(*s.pick, "x", color="cyan", ms=6)
        axes[0].plot(*s.place, "+", color="cyan", ms=7)
    axes[0].set_title(f"actions: original (yellow), {title} (cyan: pick x, place +)", fontsize=8)
    shown = axes[1].imshow(copy_depth, cmap="viridis")
    fig.colorbar(shown, ax=axes[1], label="m")
    axes[1].set_title(f"{title} depth", fontsize=8)
    shown = axes[2].imshow((copy_depth - original_depth) * 1000, cmap="coolwarm", vmin=-1, vmax=1)
    fig.colorbar(shown, ax=axes[2], label="mm")
    axes[2].set_title(f"{title} minus original depth", fontsize=8)
    for ax in axes:
        ax.set_axis_off()
    fig.tight_layout()
    return fig


class FrameScrubber:
    """A slider (and play button) over frames; redraws the frame and the signal for the chosen one."""

    def __init__(self, frames: np.ndarray, track: HandTrack, episode: Episode | None = None,
                 config: TrackerConfig | None = None, fps: float | None = None, figsize=(10, 3.6)) -> None:
        import ipywidgets as widgets

        if len(frames) != track.n_frames:
            raise ValueError(f"{len(frames)} frames but the track covers {track.n_frames}")
        self.frames, self.track, self.episode = frames, track, episode
        self.config, self.fps, self.figsize = config or TrackerConfig(), fps, figsize
        self.slider = widgets.IntSlider(value=0, min=0, max=len(frames) - 1, description="frame",
                                        continuous_update=False, layout=widgets.Layout(width="70%"))
        self.play = widgets.Play(value=0, min=0, max=len(frames) - 1, interval=80)
        widgets.jslink((self.play, "value"), (self.slider, "value"))
        self.output = widgets.Output()
        self.slider.observe(lambda change: self.show(change["new"]), names="value")
        self.widget = widgets.VBox([widgets.HBox([self.play, self.slider]), self.output])

    def figure(self, k: int):
        """The matplotlib figure for frame `k` (also what the widget shows)."""
        import matplotlib.pyplot as plt

        fig, (a, b) = plt.subplots(1, 2, figsize=self.figsize, gridspec_kw={"width_ratios": [1, 1.6]})
        state = "hand" if self.track.present[k] else "no hand"
        if self.track.bridged is not None and self.track.bridged[k]:
            state = "bridged"
        draw_frame(a, self.frames[k], self.track.landmarks[k], self.episode, title=f"frame {k} ({state})")
        draw_signal(b, self.track, self.config, self.episode, current=k, fps=self.fps)
        fig.tight_layout()
        return fig

    def show(self, k: int) -> None:
        import matplotlib.pyplot as plt

        self.output.clear_output(wait=True)
        with self.output:
            fig = self.figure(k)
            plt.show()
            plt.close(fig)

    def _ipython_display_(self) -> None:
        from IPython.display import display

        self.show(self.slider.value)
        display(self.widget)
