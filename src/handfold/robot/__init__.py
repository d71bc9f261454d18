"""`handfold.robot`: from a chosen pick and place pixel to a safe arm motion (paper: "Robot Execution").

No torch is needed here. The pieces, one job each:

- `calibration`: `fit_calibration` (pixel -> robot XY, affine least squares, per-point residuals in
  mm, degenerate input refused) and `Calibration` (JSON save / load);
- `primitive`: the paper's motion primitive as a `Plan` of `Waypoint`s (`plan_pick_and_place`, the
  wrist-yaw rule `grasp_yaw`), the `Workspace` box and limits (`check_plan`, `dry_run`);
- `arm`: the `Robot` protocol and `execute_plan`; `SimulatedArm` and `SimulatedCamera` in the cloth
  world; `TablePose` (the table in the robot frame) and the simulated calibration clicks;
- `loop`: `run_policy`, the closed loop a user runs, and `path_clearance`, `choose_grasp_width`;
- `trials`: one plan run on a copy of a cloth (`execute_on_copy`), and which layers of a folded cloth
  (`folded_in_half`) a narrow and a wide grasp take (`grasp_layers`);
- `figures`: the calibration's residuals, a plan in 3-D over the cloth, the layers a grasp moved, a
  closed-loop episode frame by frame (matplotlib, imported on first use).
"""

from .arm import (ContactError, Robot, SimulatedArm, SimulatedCamera, TablePose, calibration_error_mm,
                  calibration_targets, default_workspace, exact_pixel_to_robot, execute_plan, simulate_clicks)
from .calibration import Calibration, CalibrationError, fit_calibration
from .figures import plot_calibration, plot_grasp_layers, plot_plan_3d, plot_plans_3d, plot_robot_episode
from .loop import CameraSource, PolicyStep, RobotEpisode, choose_grasp_width, path_clearance, run_policy
from .primitive import (DESCEND, GRIPPER, MOVE, Plan, PrimitiveConfig, UnsafePlanError, Waypoint, Workspace,
                        check_plan, dry_run, grasp_yaw, plan_pick_and_place)
from .trials import LayerGrasp, PlanExecution, copy_world, execute_on_copy, folded_in_half, grasp_layers

__all__ = [
    "Calibration", "CalibrationError", "CameraSource", "ContactError", "DESCEND", "GRIPPER", "MOVE", "Plan",
    "PolicyStep", "PrimitiveConfig", "Robot", "RobotEpisode", "SimulatedArm", "SimulatedCamera", "TablePose",
    "UnsafePlanError", "Waypoint", "Workspace", "calibration_error_mm", "calibration_targets", "check_plan", "choose_grasp_width",
    "default_workspace", "dry_run", "exact_pixel_to_robot", "execute_plan", "fit_calibration", "grasp_yaw",
    "path_clearance", "plan_pick_and_place", "run_policy", "simulate_clicks",
    "LayerGrasp", "PlanExecution", "copy_world", "execute_on_copy", "folded_in_half", "grasp_layers",
    "plot_calibration", "plot_grasp_layers", "plot_plan_3d", "plot_plans_3d", "plot_robot_episode",
]
