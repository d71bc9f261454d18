"""handfold.robot: calibration, the paper's motion primitive, safety, the simulated arm, the closed loop."""

import math
import subprocess
import sys
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from handfold.cli import main
from handfold.robot import (DESCEND, GRIPPER, MOVE, Calibration, CalibrationError, ContactError, PrimitiveConfig,
                            Robot, SimulatedArm, SimulatedCamera, TablePose, UnsafePlanError, Workspace,
                            calibration_error_mm, calibration_targets, check_plan, choose_grasp_width,
                            default_workspace, dry_run,
                            exact_pixel_to_robot, execute_plan, fit_calibration, folded_in_half, grasp_yaw, path_clearance,
                            plan_pick_and_place, run_policy, simulate_clicks)
from handfold.world import NARROW_GRASP, WIDE_GRASP, ClothWorld, TableConfig, cloth_mask
from handfold.world.camera import Camera

POSE = TablePose()
TABLE = TableConfig()
WORKSPACE = default_workspace(POSE, TABLE)


def _table_pixels(camera, n=21):
    s = np.linspace(-TABLE.half, TABLE.half, n)
    xx, yy = np.meshgrid(s, s)
    return camera.table_to_pixel(np.stack([xx.ravel(), yy.ravel()], axis=1))


# ------------------------------------------------------------------ calibration
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_calibration_recovers_the_known_affine_within_1_mm_from_1_px_noise(seed):
    camera = Camera()
    targets = calibration_targets(POSE, TABLE, grid=5)
    clicks = simulate_clicks(camera, POSE, targets, noise_px=1.0, seed=seed)
    calibration = fit_calibration(clicks, targets)
    error_mm = calibration_error_mm(calibration, camera, POSE, n=21)
    assert error_mm.shape == (21 * 21,)
    assert np.sqrt(np.mean(error_mm ** 2)) < 1.0  # over the whole table
    assert error_mm.max() < 2.5
    assert calibration.table_z == pytest.approx(POSE.z)
    # residuals are the click noise (1 px ~ 1.17 mm per axis), reported per point in millimetres
    assert calibration.residuals_mm.shape == (25,) and 0.5 < calibration.rms_mm < 2.5
    assert calibration.mm_per_pixel == pytest.approx(1000 * camera.config.distance / camera.config.fx, rel=0.01)


def test_noise_free_calibration_is_exact_and_inverts():
    camera = Camera()
    targets = calibration_targets(POSE, TABLE, grid=3)
    calibration = fit_calibration(simulate_clicks(camera, POSE, targets, noise_px=0.0), targets)
    np.testing.assert_allclose(calibration.matrix, exact_pixel_to_robot(camera, POSE), atol=1e-9)
    assert calibration.max_mm < 1e-6
    pixels = _table_pixels(camera, 5)
    np.testing.assert_allclose(calibration.robot_to_pixel(calibration.pixel_to_robot(pixels)), pixels, atol=1e-6)


def test_degenerate_calibration_input_is_refused():
    camera = Camera()
    targets = calibration_targets(POSE, TABLE, grid=3)
    clicks = simulate_clicks(camera, POSE, targets, noise_px=0.0)
    with pytest.raises(CalibrationError, match="at least 4"):
        fit_calibration(clicks[:3], targets[:3])
    on_line = np.array([[0.30 + 0.1 * k, 0.0, POSE.z] for k in range(5)])
    with pytest.raises(CalibrationError, match="pixels are collinear"):
        fit_calibration(simulate_clicks(camera, POSE, on_line, noise_px=0.0), on_line)
    with pytest.raises(CalibrationError, match="robot points are collinear"):
        fit_calibration(clicks, np.repeat(targets[:1], len(clicks), axis=0))  # one point touched N times
    bad = clicks.copy()
    bad[4] = np.nan
    with pytest.raises(CalibrationError, match=r"\[4\]"):
        fit_calibration(bad, targets)
    with pytest.raises(CalibrationError, match="table_z"):
        fit_calibration(clicks, targets[:, :2])
    with pytest.raises(CalibrationError, match="shape"):
        fit_calibration(clicks, targets[:-1])


def test_a_misclicked_point_is_named():
    camera = Camera()
    targets = calibration_targets(POSE, TABLE, grid=4)
    clicks = simulate_clicks(camera, POSE, targets, noise_px=0.5, seed=3)
    clicks[6] += (25.0, -10.0)
    with pytest.raises(CalibrationError, match="correspondence 6"):
        fit_calibration(clicks, targets, max_residual_mm=5.0)


def test_calibration_saves_and_loads_as_json(tmp_path):
    camera = Camera()
    targets = calibration_targets(POSE, TABLE, grid=4)
    calibration = fit_calibration(simulate_clicks(camera, POSE, targets, noise_px=1.0, seed=1), targets)
    path = calibration.save(tmp_path / "calibration.json")
    loaded = Calibration.load(path)
    np.testing.assert_array_equal(loaded.matrix, calibration.matrix)
    np.testing.assert_allclose(loaded.residuals_mm, calibration.residuals_mm)
    assert loaded.table_z == calibration.table_z
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(CalibrationError, match="format"):
        Calibration.load(tmp_path / "other.json")
    with pytest.raises(FileNotFoundError):
        Calibration.load(tmp_path / "missing.json")


# -------------------------------------------------------------- the primitive
ACTIONS = [((0.40, 0.10), (0.60, -0.10)), ((0.50, 0.0), (0.50, 0.12)), ((0.55, -0.05), (0.35, -0.05)),
           ((0.45, 0.15), (0.47, -0.15)), ((0.60, 0.10), (0.40, 0.05))]


@pytest.mark.parametrize("pick,place", ACTIONS)
def test_plan_follows_the_paper_and_respects_the_box_and_the_wrist_yaw_rule(pick, place):
    plan = plan_pick_and_place(pick, place, WIDE_GRASP, table_z=POSE.z, clearance=0.03, workspace=WORKSPACE)
    names = [w.name for w in plan.waypoints]
    assert names == ["above pick", "turn wrist", "descend to contact", "close", "lift", "above place", "descend",
                     "open", "retreat"]
    assert [w.motion for w in plan.waypoints] == [MOVE, MOVE, DESCEND, GRIPPER, MOVE, MOVE, MOVE, GRIPPER, MOVE]
    assert all(WORKSPACE.contains(w.position) for w in plan.waypoints)
    assert all(w.speed <= WORKSPACE.max_speed for w in plan.waypoints)
    action = np.subtract(place, pick)
    closing = np.array([math.cos(plan.yaw), math.sin(plan.yaw)])
    assert abs(closing @ action) < 1e-9 * np.linalg.norm(action)  # fingers close across the action vector
    assert -math.pi / 2 < plan.yaw <= math.pi / 2
    assert all(w.yaw == plan.yaw for w in plan.waypoints[1:])
    by_name = {w.name: w for w in plan.waypoints}
    assert by_name["above pick"].gripper == WIDE_GRASP and by_name["close"].gripper == 0.0
    assert by_name["open"].gripper == WIDE_GRASP
    assert by_name["lift"].position[2] >= POSE.z + 0.03 + 0.03 - 1e-12  # clears the cloth by lift_clearance
    assert by_name["descend"].position[2] < by_name["above place"].position[2]
    assert by_name["descend to contact"].position[2] < POSE.z  # aims past the table; contact stops it
    assert by_name["above place"].position[:2] == pytest.approx(place)


def test_grasp_yaw_is_half_turn_symmetric():
    assert grasp_yaw((0, 0), (1, 0)) == pytest.approx(math.pi / 2)
    assert grasp_yaw((0, 0), (-1, 0)) == pytest.approx(math.pi / 2)
    assert grasp_yaw((0, 0), (0, 1)) == pytest.approx(0.0)
    assert grasp_yaw((0, 0), (0, -1)) == pytest.approx(0.0)
    assert grasp_yaw((0, 0), (0, 0), home_yaw=0.3) == 0.3


@pytest.mark.parametrize("pick,place,refused", [
    ((0.80, 0.0), (0.50, 0.0), "waypoint 0 'above pick'"),
    ((0.50, 0.0), (0.50, -0.30), "waypoint 5 'above place'"),
    ((0.50, 0.25), (0.50, 0.0), "y = \\+0.250 m > \\+0.210 m"),
])
def test_out_of_bounds_targets_are_refused(pick, place, refused):
    with pytest.raises(UnsafePlanError, match=refused):
        plan_pick_and_place(pick, place, NARROW_GRASP, table_z=POSE.z, workspace=WORKSPACE)


def test_speed_height_and_gripper_limits_are_enforced():
    fast = PrimitiveConfig(carry_speed=0.5)
    with pytest.raises(UnsafePlanError, match="waypoint 5 'above place'.*speed 0.5"):
        plan_pick_and_place((0.5, 0.0), (0.5, 0.1), WIDE_GRASP, table_z=POSE.z, config=fast, workspace=WORKSPACE)
    with pytest.raises(UnsafePlanError, match="waypoint 2 'descend to contact'.*speed"):
        plan_pick_and_place((0.5, 0.0), (0.5, 0.1), WIDE_GRASP, table_z=POSE.z,
                            config=PrimitiveConfig(contact_speed=0.2), workspace=WORKSPACE)
    with pytest.raises(UnsafePlanError, match="waypoint 0 'above pick'.*z = "):
        plan_pick_and_place((0.5, 0.0), (0.5, 0.1), WIDE_GRASP, table_z=POSE.z, clearance=0.5, workspace=WORKSPACE)
    with pytest.raises(UnsafePlanError, match="gripper opening 120.0 mm"):
        plan_pick_and_place((0.5, 0.0), (0.5, 0.1), 0.12, table_z=POSE.z, workspace=WORKSPACE)
    unchecked = plan_pick_and_place((0.5, 0.0), (0.9, 0.1), WIDE_GRASP, table_z=POSE.z)  # no workspace: not checked
    with pytest.raises(UnsafePlanError, match="waypoint 5"):
        check_plan(unchecked, WORKSPACE)


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match="carry_speed"):
        PrimitiveConfig(carry_speed=0.0)
    with pytest.raises(ValueError, match="place_descent"):
        PrimitiveConfig(place_descent=0.05)
    with pytest.raises(ValueError, match="exceed"):
        Workspace((0, 0, 0), (1, -1, 1))
    with pytest.raises(ValueError, match="pick"):
        plan_pick_and_place((np.nan, 0.0), (0.5, 0.1), WIDE_GRASP)


class RecordingRobot:
    """A Robot that only writes down the calls it gets."""

    def __init__(self):
        self.calls = []

    def move_to(self, position, yaw, speed):
        self.calls.append(("move_to", tuple(np.round(position, 4)), yaw, speed))

    def move_until_contact(self, position, yaw, speed):
        self.calls.append(("move_until_contact", tuple(np.round(position, 4)), yaw, speed))
        return np.array([position[0], position[1], POSE.z + 0.01])

    def set_gripper(self, width):
        self.calls.append(("set_gripper", width))


@pytest.fixture
def arm_commands(monkeypatch):
    """The names of the motion commands every SimulatedArm receives from here on, in order."""
    commands = []
    for name in ("move_to", "move_until_contact", "set_gripper"):
        def command(self, *args, _name=name, _original=getattr(SimulatedArm, name)):
            commands.append(_name)
            return _original(self, *args)
        monkeypatch.setattr(SimulatedArm, name, command)
    return commands


def test_dry_run_prints_the_plan_and_moves_nothing(capsys, arm_commands):
    """`dry_run` describes and checks a plan; `handfold plan --dry-run` sends the arm no command,
    where the same plan without it is executed (so the recorder would see a dry run that moves)."""
    plan = plan_pick_and_place((0.4, 0.1), (0.6, -0.1), NARROW_GRASP, table_z=POSE.z)
    text = dry_run(plan, WORKSPACE)
    for w in plan.waypoints:
        assert w.name in text
    assert "7 mm" in text and "top layer" in text and "dry run" in text
    with pytest.raises(UnsafePlanError):
        dry_run(plan_pick_and_place((0.4, 0.1), (0.9, -0.1), NARROW_GRASP, table_z=POSE.z), WORKSPACE)
    assert main(["plan", "--pick", "300", "250", "--place", "360", "250", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "descend to contact" in out and "nothing moved" in out
    assert arm_commands == []
    assert main(["plan", "--pick", "300", "250", "--place", "360", "250"]) == 0
    capsys.readouterr()
    assert arm_commands.count("move_until_contact") == 1 and arm_commands.count("set_gripper") == 3
    del arm_commands[:]
    assert main(["plan", "--pick", "300", "250", "--place", "639", "250", "--dry-run"]) == 2
    assert "waypoint 5 'above place'" in capsys.readouterr().err
    assert arm_commands == []


def test_execute_plan_makes_one_call_per_waypoint_in_order():
    robot = RecordingRobot()
    assert isinstance(robot, Robot)
    plan = plan_pick_and_place((0.4, 0.1), (0.6, -0.1), WIDE_GRASP, table_z=POSE.z)
    contact = execute_plan(plan, robot, WORKSPACE)
    assert contact[2] == pytest.approx(POSE.z + 0.01)
    kinds = [c[0] for c in robot.calls]
    assert kinds == ["move_to", "set_gripper", "move_to", "move_until_contact", "set_gripper", "move_to", "move_to",
                     "move_to", "set_gripper", "move_to"]
    assert [c[1] for c in robot.calls if c[0] == "set_gripper"] == [WIDE_GRASP, 0.0, WIDE_GRASP]
    with pytest.raises(UnsafePlanError):
        execute_plan(plan_pick_and_place((0.4, 0.1), (0.9, 0.0), WIDE_GRASP, table_z=POSE.z), RecordingRobot(),
                     WORKSPACE)


# ------------------------------------------------------------ the simulated arm
@pytest.fixture(scope="module")
def folded():
    """A flat cloth with its -x half folded over onto its +x half: (world, top layer, bottom layer)."""
    world, layers = folded_in_half(0)
    return world, layers["top"], layers["bottom"]


@pytest.mark.parametrize("width", [NARROW_GRASP, WIDE_GRASP])
def test_the_grasp_width_decides_the_layers_the_simulated_arm_moves(folded, width):
    world, top, bottom = folded
    start = world.state.copy()
    world = ClothWorld(seed=0)
    world.set_state(start)
    arm = SimulatedArm(world)
    assert world.state.positions[top, 2].mean() > world.state.positions[bottom, 2].mean() + 0.002  # two layers
    pick, place = POSE.table_to_robot(np.array([0.07, 0.0])), POSE.table_to_robot(np.array([0.03, 0.0]))
    plan = plan_pick_and_place(pick, place, width, table_z=POSE.z, clearance=0.02, workspace=arm.workspace)
    contact = execute_plan(plan, arm, arm.workspace)
    assert contact[2] - POSE.z == pytest.approx(2 * world.config.cloth.thickness, abs=0.004)  # on top of two layers
    moved = np.linalg.norm(world.state.positions[:, :2] - start.positions[:, :2], axis=1)
    taken = arm.last_grasp
    assert taken.size > 0 and top[taken].any()
    assert moved[top].mean() > 0.02
    if width == NARROW_GRASP:  # a narrow pinch takes and moves the top layer only
        assert not bottom[taken].any()
        assert moved[bottom].mean() < 0.002 and np.percentile(moved[bottom], 90) < 0.002
    else:  # a wide grasp takes both layers and moves them together
        assert bottom[taken].any() and moved[bottom].mean() > 0.01
    assert not arm.holding and arm.gripper == width
    trace = arm.trace_array()
    assert trace[:, 4].any() and np.all(np.isfinite(trace))
    assert all(arm.workspace.contains(p) for p in trace[:, :3])


def test_contact_is_found_on_the_cloth_or_the_table():
    world = ClothWorld(seed=0)
    arm = SimulatedArm(world)
    thickness = world.config.cloth.thickness
    on_cloth = POSE.table_to_robot(np.array([0.0, 0.0]))
    arm.move_to(np.array([*on_cloth, POSE.z + 0.04]), 0.0, 0.2)
    arm.set_gripper(NARROW_GRASP)
    stop = arm.move_until_contact(np.array([*on_cloth, POSE.z - 0.005]), 0.0, 0.02)
    assert stop[2] - POSE.z == pytest.approx(thickness, abs=1e-3)  # the cloth's top surface
    arm.move_to(np.array([*on_cloth, POSE.z + 0.04]), 0.0, 0.2)
    off_cloth = POSE.table_to_robot(np.array([0.17, 0.17]))
    arm.move_to(np.array([*off_cloth, POSE.z + 0.04]), 0.0, 0.2)
    stop = arm.move_until_contact(np.array([*off_cloth, POSE.z - 0.005]), 0.0, 0.02)
    assert stop[2] == pytest.approx(POSE.z)  # the table
    arm.set_gripper(0.0)
    assert arm.last_grasp.size == 0 and not arm.holding  # nothing to take on the bare table
    arm.move_to(np.array([*on_cloth, POSE.z + 0.04]), 0.0, 0.2)
    with pytest.raises(ContactError, match="without contact"):
        arm.move_until_contact(np.array([*on_cloth, POSE.z + 0.02]), 0.0, 0.02)
    with pytest.raises(ValueError, match="outside the arm's workspace"):
        arm.move_to(np.array([0.9, 0.0, 0.0]), 0.0, 0.2)
    with pytest.raises(ValueError, match="speed"):
        arm.move_to(np.array([*on_cloth, POSE.z + 0.05]), 0.0, 1.0)


def test_closing_in_the_air_takes_nothing():
    world = ClothWorld(seed=0)
    arm = SimulatedArm(world)
    before = world.state.positions.copy()
    arm.set_gripper(WIDE_GRASP)
    arm.set_gripper(0.0)
    arm.move_to(arm.position + np.array([0.05, 0.0, 0.0]), 0.0, 0.2)
    assert arm.last_grasp.size == 0
    np.testing.assert_array_equal(world.state.positions, before)


# --------------------------------------------------------------- the closed loop
class OutwardPolicy:
    """Stands in for a learned policy (no torch): pull the cloth pixel furthest from the centre outwards."""

    def __init__(self, place_uv=None):
        self.place_uv = place_uv

    def act(self, frame, camera):
        mask = cv2.morphologyEx(camera.crop(cloth_mask(frame.ir)).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3)))
        vs, us = np.nonzero(mask)  # opened: IR noise lights a few stray table pixels
        u0, v0, size = camera.workspace_crop()
        pts = np.stack([us + u0, vs + v0], axis=1).astype(float)
        centre = pts.mean(axis=0)
        pick = pts[np.argmax(np.linalg.norm(pts - centre, axis=1))]
        place = np.clip(pick + 0.25 * (pick - centre), (u0 + 20, v0 + 20), (u0 + size - 20, v0 + size - 20))
        if self.place_uv is not None:
            place = np.asarray(self.place_uv, float)
        return SimpleNamespace(pick_uv=pick, place_uv=place,
                               grasp_width=choose_grasp_width(frame, camera, pick, place))


def _loop_setup(seed=0):
    from handfold.world import crumpled

    world = ClothWorld(seed=seed)
    world.set_state(crumpled(world, seed))
    arm, camera = SimulatedArm(world), SimulatedCamera(world)
    targets = calibration_targets(arm.pose, world.config.table)
    calibration = fit_calibration(simulate_clicks(world.camera, arm.pose, targets, 1.0, seed), targets)
    return world, arm, camera, calibration


def test_run_policy_runs_a_few_steps_on_the_simulated_arm():
    world, arm, camera, calibration = _loop_setup()
    episode = run_policy(OutwardPolicy(), arm, camera, steps=2, calibration=calibration, workspace=arm.workspace,
                         measure=camera.measure)
    assert episode.stopped is None and len(episode.steps) == 2 and len(episode.frames) == 3
    summary = episode.summary()
    assert summary["steps"] == 2 and 0 < summary["isc"] <= 1.2 and set(summary) >= {"iou", "success"}
    assert summary["isc"] > episode.initial_metrics.coverage  # pulling outwards spreads the cloth
    for step in episode.steps:
        assert step.contact is not None and step.clearance > 0
        assert step.plan.pick == pytest.approx(tuple(calibration.pixel_to_robot(step.pick_uv)))
    assert episode.steps[0].to_dict()["plan"]["waypoints"][0]["name"] == "above pick"


def test_run_policy_runs_the_shipped_picktoplace_policy_on_the_simulated_arm():
    """The shipped network drives the arm: each step executes the policy's own choice for the frame
    captured before it, mapped through the calibration; the descent lands on the cloth, and the
    particles the last grasp took move by the planned pick -> place vector."""
    from handfold.evaluation import default_checkpoint, load_policy

    world, arm, camera, calibration = _loop_setup(1)
    policy = load_policy("picktoplace", default_checkpoint("picktoplace"))
    seen = []  # per step: the frame and camera the policy got, its action, the cloth then (for the test only)

    class Watched:
        def act(self, frame, cam):
            action = policy.act(frame, cam)
            seen.append((frame, cam, action, world.state.positions.copy()))
            return action

    episode = run_policy(Watched(), arm, camera, steps=2, calibration=calibration, workspace=arm.workspace,
                         measure=camera.measure)
    assert episode.stopped is None and len(episode.steps) == len(seen) == 2
    for k, (step, (frame, cam, action, _)) in enumerate(zip(episode.steps, seen)):
        assert frame is episode.frames[k] and cam is world.camera
        assert action.observation.mask[action.decision.pick[1], action.decision.pick[0]]
        np.testing.assert_array_equal(step.pick_uv, action.pick_uv)
        np.testing.assert_array_equal(step.place_uv, action.place_uv)
        assert step.grasp_width == action.grasp_width
        assert step.plan.pick == pytest.approx(tuple(calibration.pixel_to_robot(action.pick_uv)))
        assert step.plan.place == pytest.approx(tuple(calibration.pixel_to_robot(action.place_uv)))
        assert step.contact[:2] == pytest.approx(step.plan.pick)
        assert step.contact[2] - calibration.table_z > world.config.cloth.thickness / 2  # on cloth, not bare table
        changed = cloth_mask(episode.frames[k + 1].ir) ^ cloth_mask(frame.ir)
        assert changed.sum() > 2000  # the camera sees the cloth moved
    last, before = episode.steps[-1], seen[-1][3]
    pick, place = (arm.pose.robot_to_table(np.array(p)) for p in (last.plan.pick, last.plan.place))
    taken = arm.last_grasp
    moved = (world.state.positions[taken, :2] - before[taken, :2]).mean(axis=0)
    assert taken.size > 0 and np.linalg.norm(place - pick) > 0.05
    assert np.linalg.norm(moved - (place - pick)) < 0.03


def test_run_policy_stops_on_an_unsafe_plan_without_moving():
    world, arm, camera, calibration = _loop_setup(1)
    before = world.state.positions.copy()
    episode = run_policy(OutwardPolicy(place_uv=(2.0, 2.0)), arm, camera, steps=3, calibration=calibration,
                         workspace=arm.workspace)
    assert episode.steps == [] and "waypoint 5 'above place'" in episode.stopped
    np.testing.assert_array_equal(world.state.positions, before)
    with pytest.raises(ValueError, match="steps"):
        run_policy(OutwardPolicy(), arm, camera, steps=0, calibration=calibration, workspace=arm.workspace)


def test_path_clearance_reads_the_cloth_height_under_the_carry():
    world = ClothWorld(seed=0)
    frame = world.render(noise=False)
    centre = world.camera.table_to_pixel(np.zeros(2))
    clearance = path_clearance(frame, world.camera, centre, centre + (40, 0))
    assert clearance == pytest.approx(world.config.cloth.thickness, abs=0.002)
    corner = world.camera.table_to_pixel(np.array([0.18, 0.18]))
    assert path_clearance(frame, world.camera, corner, corner + (5, 0)) == 0.0


def test_calibrate_cli_writes_a_loadable_file(tmp_path, capsys):
    assert main(["calibrate", "--out", str(tmp_path / "c.json"), "--grid", "4", "--seed", "2"]) == 0
    assert "rms_mm" in capsys.readouterr().out
    assert len(Calibration.load(tmp_path / "c.json").pixels) == 16


def test_robot_imports_without_torch():
    code = "import sys, handfold.robot; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_grasp_reach_is_half_the_opening_or_most_of_a_particle_spacing():
    from handfold.world.actions import grasp_reach

    spacing = ClothWorld(seed=0).config.cloth.spacing
    assert grasp_reach(WIDE_GRASP, spacing) == pytest.approx(WIDE_GRASP / 2)
    assert grasp_reach(NARROW_GRASP, spacing) == pytest.approx(0.75 * spacing)
