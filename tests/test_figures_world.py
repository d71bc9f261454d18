"""handfold.world.figures: each figure draws the data it is given (notebooks 00 and 05 draw with them)."""

import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from handfold.world import SUCCESS_IOU, ClothWorld, Metrics, SeeingDemonstrator, View, cloth_mask, crumpled  # noqa: E402
from handfold.world.figures import (plot_coverages, plot_frame_channels, plot_frame_strip, plot_goal_fit,  # noqa: E402
                                    plot_seeing_view, plot_step_metrics)
from handfold.world.metrics import best_iou  # noqa: E402

HISTORY = [Metrics(0.42, 0.11), Metrics(0.71, 0.19), Metrics(0.93, 0.27), Metrics(0.48, 0.55), Metrics(0.26, 0.86)]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def crumpled_world():
    world = ClothWorld(seed=3)
    world.set_state(crumpled(world, 3))
    return world


def _line(ax, label):
    (line,) = [l for l in ax.get_lines() if l.get_label() == label]
    return line


def test_importing_the_world_figures_loads_neither_torch_nor_matplotlib():
    code = ("import sys, handfold.world.figures; "
            "print('torch' in sys.modules, 'matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_the_step_metrics_plot_draws_the_given_coverage_and_iou_per_step():
    ax = plot_step_metrics(HISTORY).axes[0]
    coverage, iou = _line(ax, "coverage"), _line(ax, "IoU with goal")
    assert list(coverage.get_xdata()) == list(range(len(HISTORY)))
    np.testing.assert_array_equal(coverage.get_ydata(), [m.coverage for m in HISTORY])
    np.testing.assert_array_equal(iou.get_ydata(), [m.iou for m in HISTORY])
    np.testing.assert_array_equal(_line(ax, "success IoU").get_ydata(), [SUCCESS_IOU, SUCCESS_IOU])


def test_the_step_metrics_plot_draws_on_the_axes_it_is_given():
    fig, ax = plt.subplots()
    assert plot_step_metrics(HISTORY[:2], ax=ax) is fig and len(fig.axes) == 1
    np.testing.assert_array_equal(_line(ax, "coverage").get_ydata(), [0.42, 0.71])
    with pytest.raises(ValueError):
        plot_step_metrics([])


def test_the_coverage_plot_draws_one_labelled_line_per_episode():
    other = [Metrics(0.40, 0.1), Metrics(0.95, 0.2)]
    ax = plot_coverages({"privileged": HISTORY, "seeing": other}).axes[0]
    np.testing.assert_array_equal(_line(ax, "privileged").get_ydata(), [m.coverage for m in HISTORY])
    np.testing.assert_array_equal(_line(ax, "seeing").get_ydata(), [0.40, 0.95])
    assert len(ax.get_lines()) == 2


def test_the_frame_channels_show_the_frames_workspace_images(crumpled_world):
    world = crumpled_world
    frame, cam = world.render(noise=False), world.camera
    axes = plot_frame_channels(frame, cam, "title").axes
    rgb, height, ir, mask = (a.get_images()[0].get_array() for a in axes[:4])
    np.testing.assert_array_equal(rgb, cam.crop(frame.rgb))
    np.testing.assert_allclose(height, cam.crop(cam.height_from_depth(frame.depth)) * 1000)
    np.testing.assert_array_equal(ir, cam.crop(frame.ir))
    np.testing.assert_array_equal(mask, cam.crop(cloth_mask(frame.ir)))
    assert np.asarray(mask).any() and not np.asarray(mask).all()


def test_the_frame_strip_titles_each_frame_with_its_metrics_and_draws_its_arrow(crumpled_world):
    world = crumpled_world
    frames = [world.render(noise=False)] * 3
    u0, v0, _ = world.camera.workspace_crop()
    pick, place = np.array([u0 + 40.0, v0 + 50.0]), np.array([u0 + 90.0, v0 + 60.0])
    fig = plot_frame_strip(frames, HISTORY[:3], world.camera, arrows=[(pick, place, "cyan"), None], cols=2)
    assert len(fig.axes) == 4  # two rows of two, the last left empty
    titles = [a.get_title() for a in fig.axes]
    assert titles[:3] == ["0: c 0.42\nIoU 0.11", "1: c 0.71\nIoU 0.19", "2: c 0.93\nIoU 0.27"] and titles[3] == ""
    (arrow,) = fig.axes[0].texts
    np.testing.assert_allclose(arrow.xy, place - (u0, v0))
    np.testing.assert_allclose(arrow.xyann, pick - (u0, v0))
    assert not fig.axes[1].texts and not fig.axes[2].texts
    np.testing.assert_array_equal(fig.axes[1].get_images()[0].get_array(), world.camera.crop(frames[1].rgb))
    with pytest.raises(ValueError):
        plot_frame_strip(frames, HISTORY[:2], world.camera)


def test_the_goal_fit_shows_the_metric_mask_and_the_iou_it_scores(crumpled_world):
    world = crumpled_world
    frame = world.render(noise=False)
    fig = plot_goal_fit(world, frame)
    mask = world.metric_mask(frame)
    np.testing.assert_array_equal(fig.axes[0].get_images()[0].get_array(), mask)
    fit = best_iou(mask, world.goal, world.metric_pixel_size)
    assert fig.axes[1].get_title() == f"goal at {np.degrees(fit.angle):.0f} deg (IoU {fit.iou:.2f})"
    goal = np.asarray(fig.axes[1].get_images()[0].get_array())
    assert goal.shape == mask.shape and goal.any()


def test_the_seeing_view_draws_the_demonstrators_square_and_pull_and_leaves_it_as_it_was(crumpled_world):
    world = crumpled_world
    view = View.of(world.render(noise=False))
    seeing = SeeingDemonstrator.for_world(world, seed=3)
    ax = plot_seeing_view(seeing, view).axes[0]
    assert seeing.square is None and seeing.phase == "smooth" and seeing.actions_taken == 0  # decided on a copy
    expected = SeeingDemonstrator.for_world(world, seed=3)
    action = expected.decide(view)
    corners = expected.square.corners(expected.width, expected.length)
    square = _line(ax, "target square")
    np.testing.assert_allclose(np.c_[square.get_xdata(), square.get_ydata()], np.vstack([corners, corners[:1]]))
    (arrow,) = ax.texts
    np.testing.assert_allclose(arrow.xy, action.place)
    np.testing.assert_allclose(arrow.xyann, action.pick)
    _, height = expected.grid.read(view)
    np.testing.assert_allclose(ax.get_images()[0].get_array(), height * 1000)
