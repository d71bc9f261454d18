"""The methods an evaluation episode runs: Human, PickToPlace, Pick+Place and Random.

Each method is an `Actor`: `act(world)` chooses one pick-and-place for the cloth the world holds
now, executes it, and returns what it did as a JSON-able dict (None once the method has finished).
The learned methods and Random are `handfold.policy` policies run by `PolicyActor`, which hands
them a rendered camera frame and the camera model, never the world.

- **Human** is the seeing demonstrator (`handfold.world.SeeingDemonstrator`), the world's stand-in
  for the paper's human and the demonstrator that made the shipped recordings: it is handed the
  camera's frames only (depth and IR, with the sensor noise the learned policies see), never the
  particles, and it stops once it has folded twice.
- **PickToPlace** and **Pick+Place** are the learned policies of `handfold.policy`: they see only the
  camera's frame, through the dataset's observation function, exactly as at training time.
- **Random** is the floor (`handfold.policy.RandomPolicy`): a uniformly random pick on the cloth
  mask and a uniformly random place in the workspace, mapped to the table as the learned policies' are.
- **oracle** is the privileged planner (`handfold.world.ScriptedDemonstrator`), for comparison only:
  it reads the particles (which side is up, which particle is which) and looks ahead on copies of
  the simulation, so what it does cannot be imitated from the camera. Not one of the paper's rows.
- **human_pick** is a diagnostic, not one of the paper's methods (`PAPER_METHODS`): the demonstrator
  chooses the pick it would make on the frame it is shown, and PickToPlace's network chooses the
  place for that pick from the same frame (`PickToPlacePolicy.place_given`). It separates the two halves of
  PickToPlace: if the full task still fails with the demonstrator's picks, the place prediction is
  what falls short, not the rule that picks. **human_pick_smooth** does the same for the smoothing
  pulls only: the demonstrator picks each pull, the network places it, and the demonstrator decides
  when to fold and folds itself, so the only thing of the network's in the episode is where each
  pull goes.
- **human_fold** and **human_smooth** are diagnostics too: they hand the task over between
  PickToPlace and the demonstrator at the fold. In ``human_fold`` PickToPlace smooths until it
  decides its first fold-like move (longer than `HANDOVER_MOVE_PX`), which is not made; the
  demonstrator folds twice from there. In ``human_smooth`` the demonstrator smooths until it would
  fold (its coverage rule, the fold reserve, or no gap worth a pull), and PickToPlace does the rest. Each says whether the student's
  smoothing, or its folding, is what the full task lacks.

Learned methods load their checkpoint with `handfold.models.load_checkpoint` (weights only).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..io import shipped_data
from ..world import ClothWorld, ScriptedDemonstrator, SeeingDemonstrator

if TYPE_CHECKING:  # the policy module imports torch; methods import it only when an actor needs a policy
    from ..policy import PickToPlacePolicy, Policy, PolicyAction

#: Method names, in the order tables list them.
METHODS = ("human", "picktoplace", "pickplace", "random", "human_pick", "human_pick_smooth", "human_fold",
           "human_smooth", "oracle")
#: The methods of the paper's tables (and Random, the floor): what the protocol runs by default.
PAPER_METHODS = ("human", "picktoplace", "pickplace", "random")
#: How the paper (and the tables) name each method.
METHOD_LABELS = {"human": "Human", "picktoplace": "PickToPlace", "pickplace": "Pick+Place", "random": "Random",
                 "human_pick": "Human pick + PickToPlace place",
                 "human_pick_smooth": "Human pulls' picks + PickToPlace places, Human folds",
                 "human_fold": "PickToPlace smooths, Human folds",
                 "human_smooth": "Human smooths, PickToPlace folds", "oracle": "Privileged planner"}
#: Learned method -> the checkpoint architecture it loads.
LEARNED_METHODS = {"picktoplace": "picktoplace", "pickplace": "pickplace", "human_pick": "picktoplace",
                   "human_pick_smooth": "picktoplace", "human_fold": "picktoplace", "human_smooth": "picktoplace"}
#: ``human_fold`` hands over at PickToPlace's first move longer than this (64x64 pixels, as
#: `diagnostics.FOLD_MOVE_PX`): the demonstrator's pulls move 13 px, its folds 20-48.
HANDOVER_MOVE_PX = 20.0
#: Where the shipped checkpoints live (`handfold.io.shipped_data`: found from the package, not the working folder).
CHECKPOINT_DIR = shipped_data() / "checkpoints"


def check_method(method: str) -> str:
    """`method` if it is one of METHODS; a ValueError naming the valid ones otherwise."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid methods: {', '.join(METHODS)}")
    return method


def default_checkpoint(method: str) -> Path:
    """The shipped checkpoint of a learned method: data/checkpoints/<architecture>.pt."""
    if check_method(method) not in LEARNED_METHODS:
        raise ValueError(f"method {method!r} has no checkpoint; learned methods: {', '.join(LEARNED_METHODS)}")
    return CHECKPOINT_DIR / f"{LEARNED_METHODS[method]}.pt"


def resolve_checkpoint(method: str, checkpoint: str | Path | None = None) -> str | None:
    """The checkpoint file a method runs with, checked to load as its architecture (None for the
    methods that need none). Raises ValueError for an unknown method, `CheckpointError` for a
    missing, unreadable or wrong-architecture checkpoint, and ValueError for a checkpoint given to a
    method that takes none."""
    check_method(method)
    if method not in LEARNED_METHODS:
        if checkpoint is not None:
            raise ValueError(f"method {method!r} takes no checkpoint, got {checkpoint}")
        return None
    from ..models import load_checkpoint

    path = Path(checkpoint) if checkpoint is not None else default_checkpoint(method)
    load_checkpoint(path, LEARNED_METHODS[method])
    return str(path)


def load_policy(method: str, checkpoint: str | Path, pick_rule: str | None = None,
                score_window: int | None = None):
    """The `handfold.policy` policy of a learned method, from its checkpoint (on the CPU); a
    PickToPlace network picks by `pick_rule` (one of `handfold.policy.PICK_RULES`; default the
    policy's own, coarse-to-fine) with picks scored over `score_window` (`handfold.policy.pick_score`;
    default `handfold.policy.SCORE_WINDOW`)."""
    from ..models import load_checkpoint
    from ..policy import make_policy, pick_search

    if check_method(method) not in LEARNED_METHODS:
        raise ValueError(f"method {method!r} is not a learned policy; learned methods: {', '.join(LEARNED_METHODS)}")
    if pick_rule is not None and LEARNED_METHODS[method] != "picktoplace":
        raise ValueError(f"method {method!r} reads its pick off a pick map: it has no pick rule to choose")
    if score_window is not None and LEARNED_METHODS[method] != "picktoplace":
        raise ValueError(f"method {method!r} reads its pick off a pick map: it has no score window to choose")
    search = None if pick_rule is None else pick_search(pick_rule)
    model, _ = load_checkpoint(checkpoint, LEARNED_METHODS[method])
    return make_policy(model, search, score_window)


def _on_table(world: ClothWorld, xy: np.ndarray) -> tuple[np.ndarray, bool]:
    """`xy` clipped into the table (a robot cannot reach past it); whether it had to be."""
    half = world.config.table.half - 1e-6
    clipped = np.clip(np.asarray(xy, dtype=np.float64), -half, half)
    return clipped, bool(np.any(clipped != xy))


class Actor(Protocol):
    """What an evaluation episode runs: `act(world)` chooses one pick-and-place for the cloth the
    world holds now, executes it and returns its episode record (`policy_record` for a policy's,
    a demonstrator's own otherwise), or None once the method has finished."""

    def act(self, world: ClothWorld) -> dict | None: ...


def policy_record(world: ClothWorld, action: "PolicyAction") -> tuple[dict, np.ndarray, np.ndarray]:
    """The episode record of a policy's action on `world`, and its pick and place clipped into the
    table (a robot cannot reach past it; the record says so when they had to be)."""
    pick, pick_clipped = _on_table(world, action.pick_xy)
    place, place_clipped = _on_table(world, action.place_xy)
    decision = action.decision
    record = {"pick_xy": pick.tolist(), "place_xy": place.tolist(), "grasp_width": float(action.grasp_width),
              "pick_px": [int(v) for v in decision.pick], "place_px": [int(v) for v in decision.place],
              "score": float(decision.score)}
    if pick_clipped or place_clipped:
        record["clipped_to_table"] = True
    return record, pick, place


def _execute_policy_action(world: ClothWorld, action: "PolicyAction") -> dict:
    """Execute a policy's action on `world` (clipped into the table); its episode record."""
    record, pick, place = policy_record(world, action)
    world.pick_and_place(pick, place, float(action.grasp_width))
    return record


def _execute_demonstrated(world: ClothWorld, demonstrator: SeeingDemonstrator, intended) -> dict:
    """Execute the demonstrator's decided action, count it as done; its episode record."""
    world.pick_and_place(intended.pick, intended.place, intended.grasp_width)
    demonstrator.advance(intended)
    return _demonstrated(intended)


class PolicyActor:
    """Runs a `handfold.policy.Policy` (learned or random) on the world's camera frames: the policy
    is handed a rendered frame and the camera model, never the world."""

    def __init__(self, policy: "Policy") -> None:
        self.policy = policy

    def act(self, world: ClothWorld) -> dict:
        """Observe the world's noisy camera frame, decide, execute; the action as a dict.

        Raises `ObservationError` when the frame gives no observation, and `SimulationError` (the
        cloth left as it was) when the action would make the simulation diverge.
        """
        return _execute_policy_action(world, self.policy.act(world.render(), world.camera))


def _demonstrated(action) -> dict:
    """A demonstrator's executed action as an episode record."""
    return {"pick_xy": action.pick.tolist(), "place_xy": action.place.tolist(),
            "grasp_width": float(action.grasp_width), "phase": action.phase}


class HumanActor:
    """The seeing demonstrator (the evaluation's Human), which decides from the world's camera frame
    alone, with the sensor noise the learned policies see; finished (None) once it has folded twice
    or used its actions."""

    def __init__(self, world: ClothWorld, seed: int, max_actions: int) -> None:
        self.demonstrator = SeeingDemonstrator.for_world(world, seed=seed, max_actions=max_actions)

    def act(self, world: ClothWorld) -> dict | None:
        action = self.demonstrator.step(world, noise=True)
        return None if action is None else _demonstrated(action)


class OracleActor:
    """The privileged planner (reads the particles, looks ahead); finished (None) once it has folded
    twice or used its actions."""

    def __init__(self, world: ClothWorld, seed: int, max_actions: int) -> None:
        self.demonstrator = ScriptedDemonstrator(world, seed=seed, max_actions=max_actions)

    def act(self, world: ClothWorld) -> dict | None:
        if world is not self.demonstrator.world:
            raise ValueError("an OracleActor acts only on the world it was made for")
        action = self.demonstrator.step()
        return None if action is None else _demonstrated(action)


class HumanPickActor:
    """The "human_pick" diagnostic: the demonstrator's pick, the network's place for it.

    Each step the world renders one (noisy) camera frame; the seeing demonstrator decides its next
    action on that frame, its pick is seen through the camera (table point -> camera pixel ->
    observation pixel, then the nearest pixel of the cloth mask: the point often lies a pixel or two
    off the mask's edge; the record's `pick_snap_px` says how far), and PickToPlace's network gives
    the place for that pick from the same frame. The action is executed as the learned policy's are:
    both pixels mapped to the table through the observed surface, the paper's grasp width. The
    demonstrator then counts the action as its own (phase included), so it folds when it would
    have, and finishes after its second fold.
    """

    def __init__(self, world: ClothWorld, seed: int, max_actions: int, policy: "PickToPlacePolicy") -> None:
        self.demonstrator = SeeingDemonstrator.for_world(world, seed=seed, max_actions=max_actions)
        self.policy = policy

    def act(self, world: ClothWorld) -> dict | None:
        from ..world import View

        frame = world.render()
        intended = self.demonstrator.decide(View.of(frame))
        if intended is None:
            return None
        return self._execute(world, frame, intended)

    def _execute(self, world: ClothWorld, frame, intended) -> dict:
        """Execute the demonstrator's decided action `intended` on `frame`: every one with the
        network's place (`_placed_by_network`)."""
        return self._placed_by_network(world, frame, intended)

    def _placed_by_network(self, world: ClothWorld, frame, intended) -> dict:
        """Execute the network's place for the demonstrator's pick of `intended`, both seen on `frame`;
        the demonstrator counts it as its own action. Its episode record."""
        from ..dataset import ObservationGeometry, observe_frame, snap_to_mask
        from ..policy import policy_action

        camera = world.camera
        observation = observe_frame(frame, camera)
        geometry = ObservationGeometry.of(camera, self.policy.size)
        seen = geometry.to_observation(camera.table_to_pixel(intended.pick))
        pick_px, snapped = snap_to_mask(seen, observation.mask, erosion=0)  # ValueError for an empty mask
        action = policy_action(observation, self.policy.place_given(observation, pick_px), camera)
        record, pick, place = policy_record(world, action)
        intended_px = geometry.to_observation(camera.table_to_pixel(intended.place))
        record.update({"phase": intended.phase, "pick_snap_px": snapped, "human_place_xy": intended.place.tolist(),
                       "human_place_px": [float(v) for v in intended_px]})
        world.pick_and_place(pick, place, float(action.grasp_width))
        self.demonstrator.advance(intended)
        return record


class HumanPickSmoothActor(HumanPickActor):
    """The ``human_pick_smooth`` diagnostic: ``human_pick`` for the smoothing only.

    The demonstrator picks each smoothing pull on the frame it is shown and PickToPlace's network
    places it (as `HumanPickActor`); when the demonstrator would fold, it makes its own fold on
    that frame, and its second. So the demonstrator chooses the picks and when to fold, and folds;
    only the pulls' places are the network's. Records carry ``by`` ("picktoplace" for a place the
    network chose, "human" for a fold).
    """

    def _execute(self, world: ClothWorld, frame, intended) -> dict:
        """A fold as the demonstrator decided it; a pull with the network's place."""
        if intended.phase != "smooth":
            return {**_execute_demonstrated(world, self.demonstrator, intended), "by": "human"}
        return {**self._placed_by_network(world, frame, intended), "by": "picktoplace"}


class HumanFoldActor:
    """The ``human_fold`` diagnostic: PickToPlace smooths, the demonstrator folds.

    Each step PickToPlace decides on the world's (noisy) camera frame; while its move is no longer
    than `HANDOVER_MOVE_PX` it is executed as the learned policy's are. Its first longer move (its
    own first fold, or a pull carried across the cloth) is not made: on that same frame the seeing
    demonstrator, told to fold, decides its first fold, and it folds with the actions that are left
    and finishes. Records carry ``by`` ("picktoplace" or "human").
    """

    def __init__(self, world: ClothWorld, seed: int, max_actions: int, policy: "PickToPlacePolicy",
                 handover_px: float = HANDOVER_MOVE_PX) -> None:
        self.demonstrator = SeeingDemonstrator.for_world(world, seed=seed, max_actions=max_actions)
        self.policy = policy
        self.handover_px = float(handover_px)
        self.folding = False

    def act(self, world: ClothWorld) -> dict | None:
        from ..world import View

        frame = world.render()
        if not self.folding:
            action = self.policy.act(frame, world.camera)
            move = np.subtract(action.decision.place, action.decision.pick)
            if float(np.hypot(*move)) <= self.handover_px:
                record = _execute_policy_action(world, action)
                self.demonstrator.actions_taken += 1
                return {**record, "by": "picktoplace"}
            self.folding = True
            self.demonstrator.phase = "fold1"
        intended = self.demonstrator.decide(View.of(frame))
        if intended is None:
            return None
        return {**_execute_demonstrated(world, self.demonstrator, intended), "by": "human"}


class HumanSmoothActor:
    """The ``human_smooth`` diagnostic: the demonstrator smooths, PickToPlace folds.

    Each step the seeing demonstrator decides on the world's (noisy) camera frame; while it would
    pull, its pull is executed. Once it would fold (its visible coverage reached, only the folds'
    actions left, or no gap of its square worth a pull), PickToPlace acts on that same frame and on
    every frame after, for the actions that are left. Records carry ``by`` ("human" or
    "picktoplace").
    """

    def __init__(self, world: ClothWorld, seed: int, max_actions: int, policy: "PickToPlacePolicy") -> None:
        self.demonstrator = SeeingDemonstrator.for_world(world, seed=seed, max_actions=max_actions)
        self.policy = policy
        self.smoothing = True

    def act(self, world: ClothWorld) -> dict | None:
        from ..world import View

        frame = world.render()
        if self.smoothing:
            intended = self.demonstrator.decide(View.of(frame))
            if intended is not None and intended.phase == "smooth":
                return {**_execute_demonstrated(world, self.demonstrator, intended), "by": "human"}
            self.smoothing = False
        return {**_execute_policy_action(world, self.policy.act(frame, world.camera)), "by": "picktoplace"}


def make_actor(method: str, world: ClothWorld, seed: int, max_actions: int, checkpoint: str | None = None,
               pick_rule: str | None = None, score_window: int | None = None) -> Actor:
    """The actor of `method` for one episode on `world` (seeded; `checkpoint` for learned methods,
    `pick_rule` and `score_window` for picktoplace: see `load_policy`)."""
    check_method(method)
    if method == "human":
        return HumanActor(world, seed, max_actions)
    if method == "oracle":
        return OracleActor(world, seed, max_actions)
    if method == "random":
        from ..policy import RandomPolicy

        return PolicyActor(RandomPolicy(seed))
    if checkpoint is None:
        raise ValueError(f"method {method!r} needs a checkpoint (see resolve_checkpoint)")
    if method == "human_pick":
        return HumanPickActor(world, seed, max_actions, load_policy(method, checkpoint))
    if method == "human_pick_smooth":
        return HumanPickSmoothActor(world, seed, max_actions, load_policy(method, checkpoint))
    if method == "human_fold":
        return HumanFoldActor(world, seed, max_actions, load_policy(method, checkpoint))
    if method == "human_smooth":
        return HumanSmoothActor(world, seed, max_actions, load_policy(method, checkpoint))
    return PolicyActor(load_policy(method, checkpoint, pick_rule, score_window))
