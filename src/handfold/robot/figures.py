"""Figures of the robot side (matplotlib, imported on first use; no torch), as notebook 05 shows them.

- `plot_calibration`: the calibration touches where the camera saw them, each residual as an
  arrow (magnified) and as a bar in millimetres;
- `plot_plan_3d` / `plot_plans_3d`: a plan in 3-D over the cloth it acted on (robot frame): the
  numbered waypoints, the fingertip path (red while holding cloth), the fingers at the grasp, the
  cloth before and after (`trials.execute_on_copy` runs the plan);
- `plot_grasp_layers`: a layered cloth before and after each grasp of `trials.grasp_layers`, from
  above and from the side, each layer in its colour;
- `plot_robot_episode`: a closed-loop `RobotEpisode` frame by frame, each frame with the action
  taken from it (yellow a wide grasp, cyan a narrow one).

Each function draws and returns the matplotlib Figure (`plot_plan_3d` draws on the 3-D axes it is
given); nothing is shown.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Mapping

import numpy as np

from ..world import WIDE_GRASP, Camera, ClothWorld, Frame
from .calibration import Calibration
from .loop import RobotEpisode
from .trials import LayerGrasp, PlanExecution

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Colours of the pick -> place arrows of an episode's frames, by grasp.
WIDE_COLOUR, NARROW_COLOUR = "yellow", "cyan"


def plot_calibration(calibration: Calibration, frame: Frame, camera: Camera, gain: float = 20) -> "Figure":
    """Left: the calibration's clicked pixels over the workspace image, each with an arrow to where
    the fitted map puts its robot point, `gain` times longer. Right: each correspondence's residual
    (mm) and their RMS. Why: a fit is only as good as its worst points; this shows where they are."""
    import matplotlib.pyplot as plt

    u0, v0, _ = camera.workspace_crop()
    clicks = calibration.pixels
    fitted = calibration.robot_to_pixel(calibration.robot_points)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    ax[0].imshow(camera.crop(frame.rgb))
    ax[0].plot(clicks[:, 0] - u0, clicks[:, 1] - v0, "y+", ms=9, label="clicked")
    ax[0].quiver(clicks[:, 0] - u0, clicks[:, 1] - v0, gain * (fitted[:, 0] - clicks[:, 0]),
                 gain * (fitted[:, 1] - clicks[:, 1]), color="cyan", angles="xy", scale_units="xy", scale=1,
                 width=0.004, label=f"residual x{gain:g}")
    ax[0].legend(fontsize=8, loc="lower right")
    ax[0].axis("off")
    ax[0].set_title("calibration touches, as the camera sees them")
    ax[1].bar(range(len(clicks)), calibration.residuals_mm, color="tab:blue")
    ax[1].axhline(calibration.rms_mm, color="k", ls="--", lw=0.8, label=f"RMS {calibration.rms_mm:.2f} mm")
    ax[1].set_xlabel("correspondence")
    ax[1].set_ylabel("residual (mm)")
    ax[1].legend()
    fig.tight_layout()
    return fig


def plot_plan_3d(ax: "Axes", execution: PlanExecution, title: str | None = None) -> "Axes":
    """Draw one executed plan on 3-D axes, robot frame: the cloth before (red) and after (grey) as
    surfaces, the planned waypoints numbered in order (blue; the guarded descent aims below the table
    and stops at the contact), the fingertip path sampled by the arm (black while open, red while
    holding cloth) and the fingers at the grasp (gold, across the action vector).
    Why: a plan is nine numbers per waypoint; in 3-D over the cloth it is obvious whether it is safe."""
    plan, arm, faces = execution.plan, execution.arm, execution.world.faces
    for points, colour, alpha in ((execution.before, "tab:red", 0.35), (execution.after, "tab:gray", 0.6)):
        ax.plot_trisurf(points[:, 0], points[:, 1], points[:, 2], triangles=faces, color=colour, alpha=alpha,
                        linewidth=0)
    waypoints = plan.positions
    ax.plot(*waypoints.T, "o--", color="tab:blue", ms=4, lw=0.8, label="planned waypoints")
    for i, p in enumerate(waypoints):
        ax.text(*p, str(i), fontsize=8, color="tab:blue")
    trace = arm.trace_array()
    held = trace[:, 4] > 0
    ax.plot(*trace[~held, :3].T, ".", color="k", ms=1, label="fingertips, open")
    ax.plot(*trace[held, :3].T, ".", color="red", ms=1.5, label="fingertips, holding cloth")
    if execution.contact is not None:
        closing = 0.5 * plan.grasp_width * np.array([math.cos(plan.yaw), math.sin(plan.yaw), 0.0])
        ax.plot(*np.stack([execution.contact - closing, execution.contact + closing]).T, "-", color="gold", lw=4,
                label="fingers at the grasp")
    ax.set_xlabel("robot x (m)")
    ax.set_ylabel("robot y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(30, -125)
    ax.set_box_aspect((1, 1, 0.4))
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def plot_plans_3d(executions: Mapping[str, PlanExecution]) -> "Figure":
    """`plot_plan_3d` of each execution side by side, titled by its key, the legend on the first."""
    import matplotlib.pyplot as plt

    if not executions:
        raise ValueError("no plan to plot")
    fig = plt.figure(figsize=(7 * len(executions), 6))
    for k, (title, execution) in enumerate(executions.items()):
        ax = plot_plan_3d(fig.add_subplot(1, len(executions), k + 1, projection="3d"), execution, title)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def plot_grasp_layers(before: ClothWorld, grasps: Mapping[str, LayerGrasp], layers: Mapping[str, np.ndarray],
                      colours: Mapping[str, str] | None = None) -> "Figure":
    """Top row: the cloth `before` and after each grasp as the camera sees it. Bottom row: the same
    from the side, each layer's particles (table x in cm, height in mm) in its colour (default:
    the bottom layer blue, the top red). Why: which layer moved is a side view's question."""
    import matplotlib.pyplot as plt

    colours = dict(colours or {"bottom": "tab:blue", "top": "tab:red"})
    order = [n for n in colours if n in layers] + [n for n in layers if n not in colours]
    panels = [("folded, before", before)] + [(f"after the {name} grasp ({g.width * 1000:.0f} mm)", g.world)
                                              for name, g in grasps.items()]
    fig, ax = plt.subplots(2, len(panels), figsize=(13 / 3 * len(panels), 6.5), squeeze=False)
    for k, (title, world) in enumerate(panels):
        positions = world.state.positions
        ax[0, k].imshow(world.camera.crop(world.render(noise=False).rgb))
        ax[0, k].set_title(title)
        ax[0, k].axis("off")
        for name in order:  # in the order of `colours`: the top layer drawn over the bottom one
            mask = layers[name]
            ax[1, k].scatter(positions[mask, 0] * 100, positions[mask, 2] * 1000, s=3, c=colours.get(name),
                             label=f"{name} layer")
        ax[1, k].set_xlabel("table x (cm)")
        ax[1, k].set_ylabel("height (mm)")
        ax[1, k].set_ylim(0, 25)
    ax[1, 0].legend(fontsize=8)
    fig.suptitle("side view: which layer moved")
    fig.tight_layout()
    return fig


def plot_robot_episode(episode: RobotEpisode, camera: Camera, cols: int = 8) -> "Figure":
    """Every frame of a closed-loop episode with its coverage and IoU (when measured), and on each
    frame the action taken from it, pick -> place (yellow: a wide grasp, cyan: a narrow one), in rows
    of `cols`. Why: the episode's numbers read against the cloth and the actions that made them."""
    from ..world.figures import plot_frame_strip

    arrows = [(s.pick_uv, s.place_uv, NARROW_COLOUR if s.grasp_width < WIDE_GRASP else WIDE_COLOUR)
              for s in episode.steps]
    return plot_frame_strip(episode.frames, episode.history, camera, arrows, cols=cols,
                            title=f"the episode: each frame with the action taken from it "
                                  f"({WIDE_COLOUR} wide, {NARROW_COLOUR} narrow)")
