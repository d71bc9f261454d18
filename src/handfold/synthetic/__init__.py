"""Synthetic human demonstrations: a rendered hand performs a demonstrator's actions (by default the seeing one).

- `hand`: a procedural articulated hand (MuJoCo MJCF), its open and solved pinch poses;
- `scene`: the hand rendered from the world's camera and composed with the cloth (depth, shadow);
- `choreography`: how a person performs one pick-and-place, frame by frame;
- `generate`: record episodes into recording folders (`handfold.recording`) with ground truth;
- `corrections`: correction recordings, the demonstrator's moves by hand on the cloths a learned
  student leaves (`handfold record-corrections`);
- `gestures`: short clips of one posture over the cloth (a fist, a thumbs-up, pointing, an open
  palm, pinches that hold cloth), recorded the same way, to test the tracker's posture test.

Command: ``python -m handfold.synthetic --episodes 15 --seed 0 --out data/recordings``.

Rendering is headless: unless you chose another backend, MuJoCo is told to use EGL (set before
MuJoCo is first imported, which is when it reads MUJOCO_GL); Mesa's EGL runs without a GPU.
"""

import os as _os

_os.environ.setdefault("MUJOCO_GL", "egl")

from .choreography import Choreographer, Timing
from .generate import RECORDING_CAMERA, EpisodeSpec, record_demonstrations, record_episode
from .gestures import GESTURES, GestureSpec, record_gesture, record_gesture_set
from .hand import SKIN_TONES, HandKinematics, HandPose, HandStyle, open_pose, pinch_pose
from .scene import HandRenderer, compose

__all__ = ["Choreographer", "EpisodeSpec", "GESTURES", "GestureSpec", "HandKinematics", "HandPose", "HandRenderer",
           "HandStyle", "RECORDING_CAMERA", "SKIN_TONES", "Timing", "compose", "open_pose", "pinch_pose",
           "record_demonstrations", "record_episode", "record_gesture", "record_gesture_set"]
