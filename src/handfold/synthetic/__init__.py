"""Synthetic human demonstrations: a rendered hand performs a demonstrator's actions (by default the seeing one).

- `hand`: a procedural articulated hand (MuJoCo MJCF), its open and solved pinch poses;
- `scene`: the hand rendered from the world's camera and composed with the cloth (depth, shadow);
- `choreography`: how a person performs one pick-and-place, frame by frame;
- `generate`: record episodes into recording folders (`handfold.recording`) with ground truth.

Command: ``python -m handfold.synthetic --episodes 15 --seed 0 --out data/recordings``.

Rendering is headless: unless you chose another backend, MuJoCo is told to use EGL (set before
MuJoCo is first imported, which is when it reads MUJOCO_GL); Mesa's EGL runs without a GPU.
"""

import os as _os

_os.environ.setdefault("MUJOCO_GL", "egl")

from .choreography import Choreographer, Timing
from .generate import RECORDING_CAMERA, EpisodeSpec, record_demonstrations, record_episode
from .hand import SKIN_TONES, HandKinematics, HandPose, HandStyle, open_pose, pinch_pose
from .scene import HandRenderer, compose

__all__ = ["Choreographer", "EpisodeSpec", "HandKinematics", "HandPose", "HandRenderer", "HandStyle",
           "RECORDING_CAMERA", "SKIN_TONES", "Timing", "compose", "open_pose", "pinch_pose",
           "record_demonstrations", "record_episode"]
