"""The cloth world: a simulated fabric workspace with an overhead RGB-D-IR camera.

No torch is needed here. The pieces, one job each:

- `config`: dataclasses for the cloth, the solver, the table and the camera;
- `physics`: position-based dynamics of the cloth (numba);
- `camera`: the overhead camera (a `handfold.geometry.PinholeCamera`) and its depth / IR / RGB rendering;
- `actions`: grasp, carry along an arc, release, settle;
- `world`: `ClothWorld`, which joins them and measures the paper's metrics;
- `initial`: smooth, crumpled (and re-crumpled) and the fixed evaluation configurations;
- `demonstrator`: the privileged scripted planner (reads the particles, looks ahead on copies);
- `seeing`: the seeing demonstrator, which acts on camera frames alone (it performs the shipped
  recordings and is the evaluation's Human): its settings, a smoothing and a folding planner;
- `metrics`: coverage, best-alignment IoU and the success criterion;
- `env`: the Gymnasium environment `ClothFoldEnv` (id ``handfold/ClothFold-v0``);
- `figures`: the course's pictures of the world (camera channels, frame strips, metrics per step),
  matplotlib imported on first use.
"""

import gymnasium as _gym

from ..geometry import NARROW_GRASP, WIDE_GRASP, paper_grasp_width
from .actions import ActionResult
from .camera import IR_CLOTH_THRESHOLD, Camera, Frame, cloth_mask
from .config import CameraConfig, ClothConfig, SimConfig, TableConfig, WorldConfig
from .demonstrator import Action, ScriptedDemonstrator
from .env import ClothFoldEnv
from .initial import EVALUATION_SEEDS, corner_flap, crumpled, evaluation_configuration, smooth
from .metrics import SUCCESS_IOU, best_iou, corners_met, coverage, episode_success, goal_polygons, is_success
from .physics import ClothState, SimulationError
from .seeing import FoldingPlanner, SeeingDemonstrator, SeeingSettings, SmoothingPlanner, View
from .world import METRIC_SIZE, ClothWorld, Metrics

ENV_ID = "handfold/ClothFold-v0"
if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="handfold.world.env:ClothFoldEnv")

__all__ = [
    "Action", "ActionResult", "Camera", "CameraConfig", "ClothConfig", "ClothFoldEnv", "ClothState",
    "ClothWorld", "ENV_ID", "EVALUATION_SEEDS", "Frame", "IR_CLOTH_THRESHOLD", "METRIC_SIZE", "Metrics",
    "NARROW_GRASP", "ScriptedDemonstrator", "SeeingDemonstrator", "SeeingSettings", "SmoothingPlanner", "FoldingPlanner", "View", "SimConfig", "SimulationError", "SUCCESS_IOU", "TableConfig",
    "WIDE_GRASP", "WorldConfig", "best_iou", "cloth_mask", "corner_flap", "coverage", "crumpled", "evaluation_configuration",
    "corners_met", "episode_success", "goal_polygons", "is_success", "paper_grasp_width", "smooth",
]
