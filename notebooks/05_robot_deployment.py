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
# # 05 · Robot deployment
#
# The last step of the paper ("Robot Execution"): the policy chooses a pick and a place *pixel*; a robot
# arm has to turn them into a safe motion. The paper maps pixels to the robot's table plane "via a simple
# linear transform", then runs one primitive: move above the pick, turn the wrist so the fingers close
# across the action vector, move down until contact, grasp, lift, move in a straight line to above the
# place, descend a little, release. The finger opening follows a heuristic: **wide (3 cm)** when the pick
# is near the cloth's edge or the place lands on the cloth (folding takes every layer), **narrow (7 mm)**
# otherwise (smoothing pinches the top layer only).
#
# We have no arm, so `handfold.robot` ships a **simulated arm** that executes plans in the cloth world,
# behind the same small `Robot` protocol a real arm's driver would implement. This notebook:
#
# 1. calibrates the camera to the robot: recovers the known pixel -> robot map from noisy clicks;
# 2. plans the primitive for the policy's first action, checks it against the workspace box and speed
#    limits (a dry run), and shows it in 3D over the cloth;
# 3. shows a narrow and a wide grasp at the same spot of a folded cloth taking one and both layers;
# 4. runs the shipped PickToPlace policy on the simulated arm from a crumpled cloth, closed loop, and
#    (if `compare_world`) the evaluation's own episode of the same policy from the same cloth.

# %% tags=["parameters"]
seed = 0                   # the crumpled cloth (held-out evaluation start `seed`), the click and camera noise
steps = 15                 # the paper's episode length
calibration_grid = 5       # touch points per side of the table (grid x grid correspondences)
click_noise_px = 1.0       # standard deviation of a person's clicks, camera pixels
checkpoint = "../data/checkpoints/picktoplace.pt"
compare_world = True       # also run the policy with the world's own (ideal) pick-and-place
output_dir = "../outputs"

# %%
import math
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from handfold.evaluation import EpisodeSpec, initial_state, run_episode
from handfold.io import write_json_atomic
from handfold.robot import (Calibration, SimulatedArm, SimulatedCamera, UnsafePlanError, calibration_error_mm,
                            calibration_targets, dry_run, execute_on_copy, fit_calibration, folded_in_half,
                            grasp_layers, path_clearance, plan_pick_and_place, plot_calibration, plot_grasp_layers,
                            plot_plans_3d, plot_robot_episode, run_policy, simulate_clicks)
from handfold.world import NARROW_GRASP, WIDE_GRASP, ClothWorld
from handfold.world.figures import plot_step_metrics

started = time.time()
out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)

# the crumpled cloth an evaluation episode of PickToPlace starts from (held-out start `seed`), so that
# section 4 can run the evaluation's own episode beside the arm's
spec = EpisodeSpec("picktoplace", "heldout", run=seed, steps=steps, seed=seed, checkpoint=checkpoint)
world = ClothWorld(seed=seed)
world.set_state(initial_state(world, spec.task, spec.configuration, spec.run))
arm, camera = SimulatedArm(world), SimulatedCamera(world)
print("the table in the robot frame:", arm.pose)
print("workspace box (robot frame, m):", arm.workspace.low, "->", arm.workspace.high)
print(f"limits: {arm.workspace.max_speed} m/s, guarded descents {arm.workspace.max_contact_speed} m/s")

# %% [markdown]
# ## 1. Calibration: pixels -> robot XY
#
# The arm touches the table at a grid of known robot positions; a person clicks the fingertip in the camera
# image each time. Here the clicks are the true projections plus Gaussian noise of `click_noise_px`. For an
# overhead camera the pixel -> table-plane map is affine, so `fit_calibration` fits
# robot_xy = A @ (u, v, 1) by least squares (the paper's linear regression), reports each point's residual
# in millimetres and refuses collinear or too few points. The touches also give the table's height in the
# robot frame. Because the simulated setup knows the true map, we can check the fit against it.

# %%
targets = calibration_targets(arm.pose, world.config.table, grid=calibration_grid)
clicks = simulate_clicks(world.camera, arm.pose, targets, noise_px=click_noise_px, seed=seed)
calibration = fit_calibration(clicks, targets)
calibration_path = calibration.save(out / "05_calibration.json")
assert np.array_equal(Calibration.load(calibration_path).matrix, calibration.matrix)

map_error = calibration_error_mm(calibration, world.camera, arm.pose)  # at 41 x 41 points over the table
print(f"{len(clicks)} correspondences, {calibration.mm_per_pixel:.2f} mm per pixel, "
      f"table at z = {calibration.table_z:+.3f} m")
print("residuals (mm):", np.round(calibration.residuals_mm, 2))
print(f"residual RMS {calibration.rms_mm:.2f} mm, max {calibration.max_mm:.2f} mm  (the click noise is "
      f"{click_noise_px * calibration.mm_per_pixel:.2f} mm per axis)")
print(f"fitted map vs the true one over the table: RMS {np.sqrt(np.mean(map_error ** 2)):.2f} mm, "
      f"max {map_error.max():.2f} mm")
print("saved", calibration_path)

frame0 = camera.capture()
plot_calibration(calibration, frame0, world.camera); plt.show()

# %% [markdown]
# The fit is exact only **on the table plane**. A point on top of the cloth is seen along a slanted ray,
# so its pixel maps to a table point nearer the image centre (parallax). The paper's linear map ignores
# this; the error is small next to a grasp's reach (~7 mm for a pinch):

# %%
for height in (0.008, 0.03):
    for radius in (0.05, 0.15):
        top = np.array([radius, 0.0, height])
        uv = world.camera.project(top)[:2]
        error = 1000 * np.linalg.norm(calibration.pixel_to_robot(uv) - arm.pose.table_to_robot(top[:2]))
        print(f"cloth {height * 1000:4.0f} mm high, {radius * 100:4.0f} cm from below the camera: {error:4.1f} mm off")

# %% [markdown]
# ## 2. The motion primitive, planned and checked
#
# The shipped PickToPlace policy chooses the first action on the crumpled cloth. Its pixels go through the
# calibration; the depth image gives the height the carry must clear; `plan_pick_and_place` writes the
# primitive as nine waypoints, each with its pose, finger opening, speed and reason, and checks every one
# against the workspace box and the speed limits. A dry run prints it and moves nothing.

# %%
from handfold.models import load_checkpoint
from handfold.policy import PickToPlacePolicy

model, checkpoint_info = load_checkpoint(checkpoint, architecture="picktoplace")
policy = PickToPlacePolicy(model)
print("policy:", checkpoint, "| trained steps:", checkpoint_info.get("step"))

action = policy.act(frame0, world.camera)
clearance = path_clearance(frame0, world.camera, action.pick_uv, action.place_uv)
plan = plan_pick_and_place(calibration.pixel_to_robot(action.pick_uv), calibration.pixel_to_robot(action.place_uv),
                           action.grasp_width, table_z=calibration.table_z, clearance=clearance,
                           workspace=arm.workspace)
print(f"pick pixel {np.round(action.pick_uv, 1)}, place pixel {np.round(action.place_uv, 1)}, "
      f"highest cloth under the carry {clearance * 1000:.0f} mm")
print(dry_run(plan, arm.workspace))

# %% [markdown]
# Safety refuses what it should: the same pick with a place 10 cm beyond the table's edge leaves the
# workspace box, and the plan is refused with the waypoint named:

# %%
off_table = arm.pose.table_to_robot(np.array([0.0, 0.30]))  # 10 cm beyond the table's far edge
try:
    plan_pick_and_place(plan.pick, off_table, plan.grasp_width, table_z=calibration.table_z, workspace=arm.workspace)
except UnsafePlanError as err:
    print("refused:", err)


# %% [markdown]
# The plan in 3D over the cloth (robot frame), executed by the simulated arm on a copy of the world
# (`execute_on_copy`, so the cloth section 4 starts from stays as it is; `plot_plans_3d` draws it): left
# the policy's first action, right a fold planned from a flat cloth's corner to the opposite one. Shown:
# the numbered waypoints as planned (the guarded descent aims 5 mm below the table and stops where the
# fingertips touch the cloth), the fingertip path the arm took (red while it held cloth), the fingers'
# closing direction at the grasp (gold, perpendicular to the action vector), and the cloth before (red)
# and after (grey).

# %%
first = execute_on_copy(world, plan, arm.pose)  # the closed loop of section 4 starts from `world` untouched
print(f"policy's action: contact {1000 * (first.contact[2] - calibration.table_z):.1f} mm above the table, "
      f"{first.arm.last_grasp.size} particles taken, {first.arm.elapsed:.1f} s of arm motion")
flat = ClothWorld(seed=seed)
corners = flat.state.positions[flat.topology.corners()[[0, 2]], :2]
corner_uv = flat.camera.table_to_pixel(corners)
fold_plan = plan_pick_and_place(calibration.pixel_to_robot(corner_uv[0]), calibration.pixel_to_robot(corner_uv[1]),
                                WIDE_GRASP, table_z=calibration.table_z, clearance=flat.config.cloth.thickness,
                                workspace=arm.workspace)
fold = execute_on_copy(flat, fold_plan, arm.pose)
fold_iou = fold.world.measure().iou
print(f"fold: wrist yaw {math.degrees(fold_plan.yaw):+.0f} deg, {fold.arm.last_grasp.size} particles taken, "
      f"IoU with the goal {fold_iou:.2f} (a single ideal fold scores at most 0.50)")

plot_plans_3d({"the policy's first action": first, "a corner-to-corner fold": fold}); plt.show()

# %% [markdown]
# ## 3. Narrow and wide grasps on a folded cloth
#
# Fold a flat cloth in half (`folded_in_half`), then grasp the double layer at the same spot with each
# width and pull 4 cm towards the fold (`grasp_layers`, each grasp on its own copy of the folded cloth).
# Closing, the simulated arm takes what its opening reaches: the 7 mm pinch only the particles of the top
# layer, the 3 cm grasp both layers.

# %%
folded, layers = folded_in_half(seed)  # layers: which particles lie in the top and the bottom layer
grasps = grasp_layers(folded, layers, {"narrow": NARROW_GRASP, "wide": WIDE_GRASP}, pick_xy=(0.07, 0.0),
                      place_xy=(0.03, 0.0), pose=arm.pose, table_z=calibration.table_z)
for name, g in grasps.items():
    print(f"{name:6s} {g.width * 1000:4.0f} mm: took {g.taken['top']} top / {g.taken['bottom']} bottom particles; "
          f"mean displacement top {g.moved_mm['top']:5.1f} mm, bottom {g.moved_mm['bottom']:5.1f} mm")
plot_grasp_layers(folded, grasps, layers); plt.show()

# %% [markdown]
# ## 4. The policy on the simulated arm, closed loop
#
# `run_policy(policy, robot, camera, steps)` is the loop a user runs: capture a frame, let the policy
# choose, map the pixels through the calibration, plan, check, execute; an unsafe plan ends the episode
# instead of moving the arm. From the crumpled cloth, `steps` actions, measured with the paper's metrics
# (coverage, best-alignment IoU, success).

# %%
loop_started = time.time()
episode = run_policy(policy, arm, camera, steps, calibration=calibration, workspace=arm.workspace,
                     measure=camera.measure)
loop_seconds = time.time() - loop_started
summary = episode.summary()
print(f"{'step':>4} {'pick (px)':>14} {'grasp':>6} {'clear':>6} {'contact':>8} {'coverage':>9} {'IoU':>6}")
for k, step in enumerate(episode.steps, start=1):
    print(f"{k:4d} {str(np.round(step.pick_uv).astype(int)):>14} {step.grasp_width * 1000:4.0f}mm "
          f"{step.clearance * 1000:4.0f}mm {(step.contact[2] - calibration.table_z) * 1000:6.1f}mm "
          f"{step.metrics.coverage:9.3f} {step.metrics.iou:6.3f}")
print(f"\nISC {summary['isc']:.3f}, best IoU {summary['iou']:.3f} (step {summary['best_step']}), "
      f"success {summary['success']}; stopped early: {episode.stopped}")
print(f"{loop_seconds:.0f} s of computing, {arm.elapsed:.0f} s of simulated arm motion")

# %%
plot_robot_episode(episode, world.camera); plt.show()
plot_step_metrics(episode.history); plt.show()

# %% [markdown]
# How much does the robot's execution cost? Beside the arm's episode, the evaluation's own episode
# (`run_episode`, as notebook 04 runs every method) of the same policy from the same crumpled cloth, with
# the world's own pick-and-place (exact table points from the depth image, an arc carry, a release just
# above the surface) instead of calibration, the straight-line primitive and a guarded descent. The policy
# is deterministic, so differences come from the execution (and from the camera noise it then sees); but
# a closed loop diverges after the first step that lands differently, so one pair of episodes says little
# (notebook 04 evaluates the policy properly, over many starts).

# %%
comparison = None
if compare_world:
    comparison = run_episode(spec).to_dict()  # the episode's record: its steps' metrics and actions
    print(f"{'':22s} {'ISC':>6} {'IoU':>6} success")
    print(f"{'simulated arm':22s} {summary['isc']:6.3f} {summary['iou']:6.3f} {summary['success']}")
    print(f"{'world pick_and_place':22s} {comparison['isc']:6.3f} {comparison['iou']:6.3f} {comparison['success']}")

# %% [markdown]
# On a real arm, replace `SimulatedArm` by a small class with the three `Robot` methods around its driver
# (`help(handfold.robot.Robot)` says how) and `SimulatedCamera` by one whose `capture()` returns the
# RealSense's depth and IR; calibrate with real touches and clicks, and start with `dry_run`. From the
# shell: `handfold calibrate --out calibration.json` and
# `handfold plan --pick U V --place U V --calibration calibration.json --dry-run`.
#
# The result file `05_robot_deployment.json` holds: the calibration (residuals per point in mm, RMS, max,
# its error against the true map), the first plan, the narrow/wide grasp measurements, the episode
# (summary, every step's pixels, plan and metrics) and, if run, the world-execution comparison.

# %%
result = {
    "parameters": {"seed": seed, "steps": steps, "calibration_grid": calibration_grid,
                   "click_noise_px": click_noise_px, "checkpoint": checkpoint},
    "calibration": {"file": str(calibration_path), "points": len(clicks),
                    "residuals_mm": calibration.residuals_mm.tolist(),
                    "rms_mm": calibration.rms_mm, "max_mm": calibration.max_mm,
                    "map_error_rms_mm": float(np.sqrt(np.mean(map_error ** 2))),
                    "map_error_max_mm": float(map_error.max()),
                    "table_z": calibration.table_z},
    "first_plan": plan.to_dict(),
    "fold_demo": {"iou": fold_iou, "particles_taken": int(fold.arm.last_grasp.size)},
    "grasps": {k: g.to_dict() for k, g in grasps.items()},
    "episode": {**summary, "history": [m.to_dict() for m in episode.history],
                "steps_detail": [s.to_dict() for s in episode.steps], "arm_motion_s": arm.elapsed,
                "compute_s": loop_seconds},
    "world_execution": comparison,
    "seconds": time.time() - started,
}
write_json_atomic(out / "05_robot_deployment.json", result, indent=2)
print("wrote", out / "05_robot_deployment.json", f"({result['seconds']:.0f} s in all)")
