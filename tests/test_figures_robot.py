"""handfold.robot.trials and handfold.robot.figures: one plan run on a copy of a cloth, the layers a grasp
takes, and the figures of notebook 05 drawing exactly the plan, trace, residuals and episode they are given."""

import math
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from handfold.robot import (LayerGrasp, PolicyStep, RobotEpisode, TablePose,  # noqa: E402
                            calibration_targets, copy_world, default_workspace, execute_on_copy, fit_calibration,
                            folded_in_half, grasp_layers, plan_pick_and_place, plot_calibration, plot_grasp_layers,
                            plot_plan_3d, plot_plans_3d, plot_robot_episode, simulate_clicks)
from handfold.world import NARROW_GRASP, WIDE_GRASP, ClothWorld, Metrics  # noqa: E402

POSE = TablePose()


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _fold_plan(world):
    """A wide corner-to-corner fold of the flat cloth, robot frame, exact table height."""
    corners = world.state.positions[world.topology.corners()[[0, 2]], :2]
    return plan_pick_and_place(POSE.table_to_robot(corners[0]), POSE.table_to_robot(corners[1]), WIDE_GRASP,
                               table_z=POSE.z, clearance=world.config.cloth.thickness,
                               workspace=default_workspace(POSE, world.config.table))


@pytest.fixture(scope="module")
def fold():
    """(the flat world it started from, a copy of its state before, the execution of the fold on a copy)."""
    world = ClothWorld(seed=0)
    start = world.state.copy()
    return world, start, execute_on_copy(world, _fold_plan(world), POSE)


@pytest.fixture(scope="module")
def layered():
    folded, layers = folded_in_half(0)
    grasps = grasp_layers(folded, layers, {"narrow": NARROW_GRASP, "wide": WIDE_GRASP}, (0.07, 0.0), (0.03, 0.0),
                          pose=POSE)
    return folded, layers, grasps


# ------------------------------------------------------------------------------------------- trials
def test_importing_the_robot_package_and_its_figures_loads_neither_torch_nor_matplotlib():
    code = "import sys, handfold.robot.figures; print('torch' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_copy_world_copies_the_cloth_and_the_noise_and_shares_neither():
    world = ClothWorld(seed=5)
    world.pick_and_place(np.array([0.0, 0.0]), np.array([0.03, 0.0]))
    other = copy_world(world)
    np.testing.assert_array_equal(other.state.positions, world.state.positions)
    np.testing.assert_array_equal(other.render().depth, world.render().depth)  # the same next noise draw
    other.state.positions[:, 2] += 0.01
    assert not np.allclose(other.state.positions, world.state.positions)


def test_execute_on_copy_runs_the_plan_on_a_copy_and_leaves_the_world_as_it_was(fold):
    world, start, execution = fold
    np.testing.assert_array_equal(world.state.positions, start.positions)
    assert execution.world is not world
    np.testing.assert_allclose(execution.before, POSE.table_to_robot(start.positions))
    assert execution.arm.last_grasp.size > 0 and execution.contact is not None
    assert np.abs(execution.after - execution.before).max() > 0.05  # the corner was carried across
    assert execution.world.measure().iou > 0.3  # a single fold: the big triangle, roughly half the goal


def test_a_narrow_grasp_takes_the_top_layer_only_and_a_wide_one_both(layered):
    folded, layers, grasps = layered
    narrow, wide = grasps["narrow"], grasps["wide"]
    assert isinstance(narrow, LayerGrasp) and narrow.width == NARROW_GRASP and wide.width == WIDE_GRASP
    assert narrow.taken["top"] > 0 and narrow.taken["bottom"] == 0
    assert wide.taken["top"] > 0 and wide.taken["bottom"] > 0
    assert narrow.moved_mm["top"] > 20 and narrow.moved_mm["bottom"] < 2
    assert wide.moved_mm["bottom"] > 10
    assert narrow.to_dict() == {"width_mm": NARROW_GRASP * 1000, "taken_top": narrow.taken["top"], "taken_bottom": 0,
                                "moved_top_mm": narrow.moved_mm["top"], "moved_bottom_mm": narrow.moved_mm["bottom"]}
    assert not (layers["top"] & layers["bottom"]).any() and layers["top"].sum() > 100
    assert folded.state.positions[layers["top"], 2].mean() > folded.state.positions[layers["bottom"], 2].mean()


# ------------------------------------------------------------------------------------------ figures
def _line(ax, label):
    (line,) = [l for l in ax.get_lines() if l.get_label() == label]
    return line


def _xyz(line):
    return np.c_[line.get_data_3d()] if hasattr(line, "get_data_3d") else np.c_[tuple(line._verts3d)]


def test_the_3d_plan_draws_the_plans_waypoints_the_arms_trace_and_the_fingers(fold):
    _, _, execution = fold
    fig = plt.figure()
    ax = plot_plan_3d(fig.add_subplot(projection="3d"), execution, "fold")
    plan, trace = execution.plan, execution.arm.trace_array()
    np.testing.assert_allclose(_xyz(_line(ax, "planned waypoints")), plan.positions)
    assert [t.get_text() for t in ax.texts] == [str(i) for i in range(len(plan.waypoints))]
    held = trace[:, 4] > 0
    assert held.any() and (~held).any()
    np.testing.assert_allclose(_xyz(_line(ax, "fingertips, holding cloth")), trace[held, :3])
    np.testing.assert_allclose(_xyz(_line(ax, "fingertips, open")), trace[~held, :3])
    fingers = _xyz(_line(ax, "fingers at the grasp"))
    np.testing.assert_allclose(fingers.mean(axis=0), execution.contact)
    across = fingers[1] - fingers[0]
    assert np.linalg.norm(across) == pytest.approx(plan.grasp_width)
    assert math.atan2(across[1], across[0]) == pytest.approx(plan.yaw)
    assert len(ax.collections) == 2 and ax.get_title() == "fold"  # the cloth before and after


def test_the_3d_plans_figure_has_one_panel_per_plan_titled_by_its_key(fold):
    _, _, execution = fold
    fig = plot_plans_3d({"first": execution, "second": execution})
    assert [a.get_title() for a in fig.axes] == ["first", "second"]
    assert fig.axes[0].get_legend() is not None and fig.axes[1].get_legend() is None
    with pytest.raises(ValueError):
        plot_plans_3d({})


def test_the_calibration_figure_draws_each_residual_as_a_bar_and_a_magnified_arrow():
    world = ClothWorld(seed=0)
    targets = calibration_targets(POSE, world.config.table, grid=4)
    calibration = fit_calibration(simulate_clicks(world.camera, POSE, targets, noise_px=1.5, seed=1), targets)
    fig = plot_calibration(calibration, world.render(noise=False), world.camera, gain=10)
    left, right = fig.axes[:2]
    np.testing.assert_allclose([b.get_height() for b in right.patches], calibration.residuals_mm)
    (quiver,) = left.collections
    u0, v0, _ = world.camera.workspace_crop()
    np.testing.assert_allclose(quiver.X, calibration.pixels[:, 0] - u0)
    np.testing.assert_allclose(quiver.Y, calibration.pixels[:, 1] - v0)
    fitted = calibration.robot_to_pixel(calibration.robot_points)
    np.testing.assert_allclose(quiver.U, 10 * (fitted[:, 0] - calibration.pixels[:, 0]))
    np.testing.assert_allclose(quiver.V, 10 * (fitted[:, 1] - calibration.pixels[:, 1]))
    np.testing.assert_allclose(right.get_lines()[0].get_ydata(), [calibration.rms_mm] * 2)


def test_the_layers_figure_shows_each_layers_particles_from_the_side(layered):
    folded, layers, grasps = layered
    fig = plot_grasp_layers(folded, grasps, layers)
    side = fig.axes[3:6]
    assert len(fig.axes) == 6
    for ax, world in zip(side, [folded, grasps["narrow"].world, grasps["wide"].world]):
        positions = world.state.positions
        assert [c.get_label() for c in ax.collections] == ["bottom layer", "top layer"]  # the top one drawn last
        for collection, name in zip(ax.collections, ["bottom", "top"]):
            np.testing.assert_allclose(collection.get_offsets(),
                                       np.c_[positions[layers[name], 0] * 100, positions[layers[name], 2] * 1000])
    assert "narrow" in fig.axes[1].get_title() and "7 mm" in fig.axes[1].get_title()


def test_the_episode_figure_draws_each_action_on_the_frame_it_was_taken_from():
    world = ClothWorld(seed=0)
    frame = world.render(noise=False)
    u0, v0, _ = world.camera.workspace_crop()
    steps = [PolicyStep(np.array([u0 + 30.0, v0 + 40.0]), np.array([u0 + 80.0, v0 + 45.0]), WIDE_GRASP, 0.01, None,
                        None, Metrics(0.8, 0.3)),
             PolicyStep(np.array([u0 + 60.0, v0 + 20.0]), np.array([u0 + 65.0, v0 + 90.0]), NARROW_GRASP, 0.01, None,
                        None, Metrics(0.9, 0.4))]
    episode = RobotEpisode(steps, [frame] * 3, Metrics(0.5, 0.2))
    fig = plot_robot_episode(episode, world.camera, cols=2)
    assert len(fig.axes) == 4
    assert [a.get_title() for a in fig.axes[:3]] == ["0: c 0.50\nIoU 0.20", "1: c 0.80\nIoU 0.30",
                                                     "2: c 0.90\nIoU 0.40"]
    for ax, step, colour in zip(fig.axes, steps, ("yellow", "cyan")):
        (arrow,) = ax.texts
        np.testing.assert_allclose(arrow.xy, step.place_uv - (u0, v0))
        np.testing.assert_allclose(arrow.xyann, step.pick_uv - (u0, v0))
        assert matplotlib.colors.same_color(arrow.arrow_patch.get_edgecolor(), colour)
    assert not fig.axes[2].texts  # the last frame: no action taken from it

