"""The paper's evaluation protocol, run closed-loop in the cloth world.

An **episode** sets the task's initial cloth and measures it (step 0), then `steps` times lets the
method act once (observe, decide, pick and place; the cloth settles) and measures again. Each step
records the coverage, the best-alignment IoU, whether the cloth is folded (`handfold.world.Metrics`,
on a noise-free render: the experimenter's view) and the chosen action. The episode's metrics are
the paper's:

- **success**: `handfold.world.episode_success` over the steps (the quantitative stand-in for the
  paper's judgement, at the step of best IoU);
- **IoU**: the best IoU over all steps, the initial state included ("the highest IoU across all
  timesteps");
- **ISC**: the best coverage over all steps.

**Tasks** (`TASKS`): ``full`` starts from the three fixed crumpled configurations of
`handfold.world.evaluation_configuration`, each re-crumpled afresh for run r (the same crumple with
small variations, then a small shift and turn), as a person re-creates the cloth by hand, so every
run is an independent start near its configuration; ``smooth`` starts from a flat cloth
(`handfold.world.smooth` with seed ``SMOOTH_SEED + run``: a pose near the table's centre, either
side up); ``heldout`` starts run r from its own crumpled seed ``HELDOUT_SEED + run``, which no
demonstration, tuning run or benchmark uses. The paper: 3 x 5 runs and 5 runs, 15 steps each.

**Seeds**: an episode's seed (the camera's noise, the demonstrator's and Random's draws) is a
function of (seed, task, configuration, run) and not of the method, so every method starts from the
same cloth seen through the same noise. The same arguments give the same records, whether episodes
run in one process or many (torch runs single-threaded in each).

Episodes run in `workers` processes ('spawn' context: numba and torch are not fork-safe after use).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Mapping, Sequence

import numpy as np

from ..io import file_sha256
from ..world import (EVALUATION_SEEDS, ClothState, ClothWorld, Metrics, SimulationError, crumpled,
                     episode_success, evaluation_configuration, smooth)
from .methods import METHOD_LABELS, METHODS, PAPER_METHODS, check_method, make_actor, resolve_checkpoint
from .tables import wilson_interval

#: Task name -> what it starts from.
TASKS = {"full": "crumpled: the three fixed evaluation configurations", "smooth": "a smooth (flat) cloth",
         "heldout": "crumpled: a fresh seed per run that no demonstration, tuning or benchmark uses"}
#: How the paper names each task (``heldout`` is ours: the paper had three configurations only).
TASK_LABELS = {"full": "Full task (crumpled initial configuration)", "smooth": "Smooth initial configuration",
               "heldout": "Full task from held-out crumpled starts"}
#: The paper's protocol: runs per configuration and steps per episode.
DEFAULT_RUNS = 5
DEFAULT_STEPS = 15
#: Run r of the smooth task starts from `smooth(world, SMOOTH_SEED + r)`.
SMOOTH_SEED = 2000
#: Run r of the held-out task starts from `crumpled(world, HELDOUT_SEED + r)`: the recordings use
#: seeds 0-14, the demonstrations curve's extra recordings 100-129 (benchmarks/demonstrations.py), the
#: evaluation configurations 1001-1003, the demonstrator's tuning 5000-5031 and its benchmark 20000-20049.
HELDOUT_SEED = 40000
#: Side (pixels) of the RGB snapshots of the workspace an episode keeps with `keep_images`.
SNAPSHOT_SIZE = 128
#: The methods, slowest episode first: a pool of workers starts the long episodes first so that
#: none is left running alone at the end (the measured seconds behind the order: docs/design.md,
#: section 8; the handover diagnostics are placed beside their nearest measured method, unmeasured).
SLOWEST_FIRST = ("human_pick", "human_pick_smooth", "human_fold", "oracle", "picktoplace", "human_smooth", "human", "random",
                 "pickplace")
FORMAT = "handfold-evaluation"
PROTOCOL_FORMAT = "handfold-evaluation-protocol"
VERSION = 1


def check_task(task: str) -> str:
    """`task` if it is one of TASKS; a ValueError naming the valid ones otherwise."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    return task


def task_configurations(task: str) -> tuple[int, ...]:
    """The initial configurations of a task: 0-2 for ``full``, the single 0 for ``smooth`` and
    ``heldout`` (whose runs each start from their own seed)."""
    return tuple(range(len(EVALUATION_SEEDS))) if check_task(task) == "full" else (0,)


def initial_state(world: ClothWorld, task: str, configuration: int, run: int) -> ClothState:
    """The cloth an episode of `task` starts from (configuration, run); the world is left as it was."""
    if configuration not in task_configurations(task):
        raise ValueError(f"task {task!r} has configurations {list(task_configurations(task))}, got {configuration!r}")
    if not (isinstance(run, (int, np.integer)) and run >= 0):
        raise ValueError(f"run must be an integer >= 0, got {run!r}")
    if task == "full":
        return evaluation_configuration(world, int(configuration), int(run))
    if task == "heldout":
        return crumpled(world, HELDOUT_SEED + int(run))
    return smooth(world, SMOOTH_SEED + int(run))


def episode_seed(seed: int, task: str, configuration: int, run: int) -> int:
    """The seed of one episode: the same for every method (see the module docstring)."""
    task_index = list(TASKS).index(check_task(task))
    return int(np.random.SeedSequence([int(seed), task_index, int(configuration), int(run)]).generate_state(1)[0])


@dataclass(frozen=True)
class EpisodeSpec:
    """What one episode runs: method, task, initial configuration and run, its length and seed.

    `checkpoint` is the learned method's checkpoint file (see `resolve_checkpoint`); `keep_images`
    keeps RGB snapshots of the initial and the best-IoU state (not saved to JSON); `pick_rule`
    (picktoplace only) names the policy's pick rule (`handfold.policy.PICK_RULES`; None: its default)
    and `score_window` its pick score's window (`handfold.policy.pick_score`; None: its default).
    """

    method: str
    task: str
    configuration: int = 0
    run: int = 0
    steps: int = DEFAULT_STEPS
    seed: int = 0
    checkpoint: str | None = None
    keep_images: bool = False
    pick_rule: str | None = None
    score_window: int | None = None

    def __post_init__(self) -> None:
        check_method(self.method)
        if self.pick_rule is not None:
            from ..policy import check_pick_rule

            if self.method != "picktoplace":
                raise ValueError(f"a pick rule is PickToPlace's; method {self.method!r} has none")
            check_pick_rule(self.pick_rule)
        if self.score_window is not None:
            from ..policy import check_score_window

            if self.method != "picktoplace":
                raise ValueError(f"a score window is PickToPlace's; method {self.method!r} has none")
            check_score_window(self.score_window)
        if self.configuration not in task_configurations(self.task):
            raise ValueError(f"task {self.task!r} has configurations {list(task_configurations(self.task))}, "
                             f"got {self.configuration!r}")
        if not (isinstance(self.steps, (int, np.integer)) and self.steps >= 1):
            raise ValueError(f"steps must be an integer >= 1, got {self.steps!r}")
        if not (isinstance(self.run, (int, np.integer)) and self.run >= 0):
            raise ValueError(f"run must be an integer >= 0, got {self.run!r}")

    @property
    def episode_seed(self) -> int:
        return episode_seed(self.seed, self.task, self.configuration, self.run)


@dataclass
class StepRecord:
    """One step of an episode: the metrics after it and the action that led there (None at step 0)."""

    step: int
    coverage: float
    iou: float
    folded: bool
    action: dict | None = None
    error: str | None = None  # the action failed (the simulation would diverge); the cloth is unchanged

    @property
    def metrics(self) -> Metrics:
        return Metrics(self.coverage, self.iou, self.folded)

    def to_dict(self) -> dict:
        out = {"step": self.step, "coverage": self.coverage, "iou": self.iou, "folded": self.folded,
               "action": self.action}
        if self.error is not None:
            out["error"] = self.error
        return out

    @staticmethod
    def from_dict(data: dict) -> "StepRecord":
        return StepRecord(int(data["step"]), float(data["coverage"]), float(data["iou"]), bool(data["folded"]),
                          data.get("action"), data.get("error"))


@dataclass
class EpisodeRecord:
    """One episode's steps and the paper's episode metrics (success, best IoU, best coverage = ISC)."""

    method: str
    task: str
    configuration: int
    run: int
    seed: int  # the episode's own seed (`episode_seed`)
    steps: list[StepRecord]
    stopped: str | None = None  # why it ended before its last step (the demonstrator finished, ...)
    wall_s: float = 0.0
    images: dict[str, np.ndarray] = field(default_factory=dict)  # "initial", "best": RGB snapshots

    def __post_init__(self) -> None:
        if not self.steps:
            raise ValueError("an episode record needs at least the initial measurement (step 0)")

    @property
    def best_step(self) -> int:
        return episode_success([s.metrics for s in self.steps])[0]

    @property
    def success(self) -> bool:
        return episode_success([s.metrics for s in self.steps])[1]

    @property
    def iou(self) -> float:
        """The best IoU over the episode's steps."""
        return max(s.iou for s in self.steps)

    @property
    def isc(self) -> float:
        """The intermediate smoothing coverage: the best coverage over the episode's steps."""
        return max(s.coverage for s in self.steps)

    @property
    def actions(self) -> int:
        return sum(s.action is not None for s in self.steps)

    def to_dict(self) -> dict:
        """JSON-able record (no images, no timing: the same seeds give the same dict)."""
        return {"method": self.method, "task": self.task, "configuration": self.configuration, "run": self.run,
                "seed": self.seed, "success": self.success, "iou": self.iou, "isc": self.isc,
                "best_step": self.best_step, "actions": self.actions, "initial_coverage": self.steps[0].coverage,
                "initial_iou": self.steps[0].iou, "stopped": self.stopped, "steps": [s.to_dict() for s in self.steps]}

    @staticmethod
    def from_dict(data: dict) -> "EpisodeRecord":
        return EpisodeRecord(data["method"], data["task"], int(data["configuration"]), int(data["run"]),
                             int(data["seed"]), [StepRecord.from_dict(s) for s in data["steps"]], data.get("stopped"))


def _snapshot(world: ClothWorld, frame) -> np.ndarray:
    import cv2

    crop = world.camera.crop(frame.rgb)
    return cv2.resize(crop, (SNAPSHOT_SIZE, SNAPSHOT_SIZE), interpolation=cv2.INTER_AREA)


def run_episode(spec: EpisodeSpec) -> EpisodeRecord:
    """Run one episode in this process (see the module docstring); returns its record."""
    from ..dataset import ObservationError

    started = time.perf_counter()
    seed = spec.episode_seed
    world = ClothWorld(seed=seed)
    world.set_state(initial_state(world, spec.task, spec.configuration, spec.run))
    actor = make_actor(spec.method, world, seed, spec.steps, spec.checkpoint, spec.pick_rule, spec.score_window)
    steps: list[StepRecord] = []
    images: dict[str, np.ndarray] = {}

    def measure(step: int, action: dict | None, error: str | None = None) -> None:
        frame = world.render(noise=False)
        m = world.measure(frame)
        steps.append(StepRecord(step, m.coverage, m.iou, m.folded, action, error))
        if spec.keep_images and (step == 0 or m.iou > max(s.iou for s in steps[:-1])):
            images["best"] = _snapshot(world, frame)
            images.setdefault("initial", images["best"])

    measure(0, None)
    stopped = None
    for step in range(1, spec.steps + 1):
        try:
            action = actor.act(world)
        except ObservationError as err:
            stopped = f"step {step}: the camera frame gave no observation: {err}"
            break
        except SimulationError as err:
            measure(step, None, f"the action was refused: {err}")
            continue
        if action is None:
            stopped = f"the method finished after {step - 1} actions"
            break
        measure(step, action)
    return EpisodeRecord(spec.method, spec.task, spec.configuration, spec.run, seed, steps, stopped,
                         time.perf_counter() - started, images)


def _init_worker() -> None:
    """One thread per worker process for torch and OpenCV (the workers share the cores)."""
    import cv2

    cv2.setNumThreads(1)
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)


@contextmanager
def _single_threaded_torch() -> Iterator[None]:
    """torch single-threaded for the episodes run in this process (as in a worker), then restored."""
    try:
        import torch
    except ImportError:
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def default_workers() -> int:
    """One worker per core."""
    return os.cpu_count() or 1


def run_episodes(specs: Sequence[EpisodeSpec], workers: int | None = None, progress: bool = True,
                 desc: str = "episodes") -> list[EpisodeRecord]:
    """Run episodes, in `workers` processes (default: one per core; 1 = in this process), the
    longest first; returns their records in the order of `specs`, with a progress bar on stderr.

    Worker processes are spawned, so the calling program must be importable: a notebook, a test or
    a script file works; a script piped in on stdin does not (Python's 'spawn' limitation; use
    workers=1 there)."""
    from tqdm import tqdm

    workers = default_workers() if workers is None else workers
    if not (isinstance(workers, (int, np.integer)) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    order = sorted(range(len(specs)), key=lambda i: SLOWEST_FIRST.index(specs[i].method))
    records: list[EpisodeRecord | None] = [None] * len(specs)
    with tqdm(total=len(specs), desc=desc, unit="episode", file=sys.stderr, disable=not progress) as bar:
        if workers == 1 or len(specs) <= 1:
            with _single_threaded_torch():
                for i in order:
                    records[i] = run_episode(specs[i])
                    bar.update(1)
        else:
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(min(int(workers), len(specs)), mp_context=context,
                                     initializer=_init_worker) as pool:
                futures = {pool.submit(run_episode, specs[i]): i for i in order}
                try:
                    for future in as_completed(futures):
                        records[futures[future]] = future.result()
                        bar.update(1)
                except BaseException:  # a failed episode or an interrupt: do not start the others
                    pool.shutdown(wait=False, cancel_futures=True)
                    raise
    return records


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def summarize(records: Sequence[EpisodeRecord]) -> dict:
    """Episodes, successes, success rate with its 95% Wilson interval, mean IoU, ISC and initial IoU."""
    n, k = len(records), sum(r.success for r in records)
    low, high = wilson_interval(k, n) if n else (None, None)
    return {"episodes": n, "successes": int(k), "success_rate": k / n if n else None,
            "success_interval_95": [low, high], "iou_mean": _mean([r.iou for r in records]),
            "isc_mean": _mean([r.isc for r in records]), "initial_iou_mean": _mean([r.steps[0].iou for r in records]),
            "initial_coverage_mean": _mean([r.steps[0].coverage for r in records]),
            "actions_mean": _mean([r.actions for r in records])}


@dataclass
class Evaluation:
    """All episodes of one method on one task, with the parameters they ran with."""

    method: str
    task: str
    records: list[EpisodeRecord]
    runs: int = DEFAULT_RUNS
    configurations: tuple[int, ...] = (0, 1, 2)
    steps: int = DEFAULT_STEPS
    seed: int = 0
    checkpoint: str | None = None
    checkpoint_sha256: str | None = None
    pool_wall_s: float = 0.0  # wall time of the pool of workers that ran these (and other) episodes
    pick_rule: str | None = None  # PickToPlace's pick rule (None: another method, or a file that did not record it)
    score_window: int | None = None  # PickToPlace's pick score window (None: another method, or not recorded)
    first_run: int = 0  # the runs are first_run .. first_run + runs - 1 of each configuration

    @property
    def label(self) -> str:
        return METHOD_LABELS[self.method]

    @property
    def successes(self) -> int:
        return sum(r.success for r in self.records)

    @property
    def success_rate(self) -> float:
        return self.successes / len(self.records)

    @property
    def success_interval(self) -> tuple[float, float]:
        """95% Wilson interval of the success rate."""
        return wilson_interval(self.successes, len(self.records))

    @property
    def iou_mean(self) -> float:
        return float(np.mean([r.iou for r in self.records]))

    @property
    def isc_mean(self) -> float:
        return float(np.mean([r.isc for r in self.records]))

    def for_configuration(self, configuration: int) -> list[EpisodeRecord]:
        return [r for r in self.records if r.configuration == configuration]

    def per_configuration(self) -> list[dict]:
        """`summarize` of each initial configuration's episodes."""
        return [{"configuration": c, **summarize(self.for_configuration(c))} for c in self.configurations]

    def to_dict(self) -> dict:
        """The JSON document: parameters, summary, per-configuration summaries, every episode's record,
        and `timing` (the only part that differs between two runs with the same arguments)."""
        return {"format": FORMAT, "version": VERSION, "task": self.task, "method": self.method,
                "label": self.label, "runs": self.runs, "configurations": list(self.configurations),
                "steps": self.steps, "seed": self.seed, "checkpoint": self.checkpoint,
                "checkpoint_sha256": self.checkpoint_sha256, "pick_rule": self.pick_rule,
                "score_window": self.score_window, "first_run": self.first_run, **summarize(self.records),
                "per_configuration": self.per_configuration(), "records": [r.to_dict() for r in self.records],
                "timing": {"pool_wall_s": self.pool_wall_s, "episode_wall_s": [r.wall_s for r in self.records]}}

    @staticmethod
    def from_dict(data: dict) -> "Evaluation":
        if data.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} document (format {data.get('format')!r})")
        records = [EpisodeRecord.from_dict(r) for r in data["records"]]
        for r, wall in zip(records, data.get("timing", {}).get("episode_wall_s", [])):
            r.wall_s = float(wall)
        return Evaluation(data["method"], data["task"], records, int(data["runs"]), tuple(data["configurations"]),
                          int(data["steps"]), int(data["seed"]), data.get("checkpoint"),
                          data.get("checkpoint_sha256"), float(data.get("timing", {}).get("pool_wall_s", 0.0)),
                          data.get("pick_rule"), data.get("score_window"), int(data.get("first_run", 0)))


def episode_specs(method: str, task: str, runs: int = DEFAULT_RUNS, configurations: Sequence[int] | None = None,
                  steps: int = DEFAULT_STEPS, seed: int = 0, checkpoint: str | None = None,
                  keep_images: bool = False, pick_rule: str | None = None,
                  score_window: int | None = None, first_run: int = 0) -> list[EpisodeSpec]:
    """The episodes of one method on one task: every configuration (default: all of the task's) x
    `runs` runs, numbered from `first_run` (`pick_rule`, `score_window`: see `EpisodeSpec`). Runs past
    the tables' (e.g. held-out runs 100 on) are starts that no table reports, for tuning a rule
    without looking at the starts it will be judged on."""
    check_method(method)
    configurations = task_configurations(task) if configurations is None else tuple(configurations)
    if not configurations:
        raise ValueError("configurations must name at least one initial configuration")
    if not (isinstance(runs, (int, np.integer)) and runs >= 1):
        raise ValueError(f"runs must be an integer >= 1, got {runs!r}")
    first = check_first_run(first_run)
    return [EpisodeSpec(method, task, int(c), r, steps, seed, checkpoint, keep_images, pick_rule, score_window)
            for c in configurations for r in range(first, first + runs)]


def check_first_run(first_run: int) -> int:
    """`first_run` if it is a whole number >= 0 (the number of the first run of each configuration)."""
    if isinstance(first_run, bool) or not (isinstance(first_run, (int, np.integer)) and first_run >= 0):
        raise ValueError(f"first_run must be an integer >= 0, got {first_run!r}")
    return int(first_run)


def evaluate_protocol(methods: Sequence[str] = PAPER_METHODS, tasks: Sequence[str] = tuple(TASKS),
                      runs: int | Mapping[str, int] = DEFAULT_RUNS,
                      configurations: Sequence[int] | None = None, steps: int = DEFAULT_STEPS, seed: int = 0,
                      checkpoints: dict[str, str | Path] | None = None, workers: int | None = None,
                      progress: bool = True, keep_images: bool = False,
                      pick_rule: str | None = None,
                      score_window: int | None = None, first_run: int = 0) -> dict[str, dict[str, Evaluation]]:
    """Every method on every task, all episodes in one pool of workers; task -> method -> Evaluation.

    `methods` default to the paper's (`PAPER_METHODS`); the diagnostic ``human_pick`` is run when named.

    `runs`: runs per initial configuration, one number for every task or a task -> runs mapping
    (the smooth and held-out tasks have a single configuration, so they need more runs for the same
    interval). `configurations` restricts the full task's configurations (the others have only 0);
    `checkpoints` maps learned methods to checkpoint files (default: the shipped ones in
    data/checkpoints/). Checkpoints are checked before any episode starts. `pick_rule` is
    PickToPlace's (`handfold.policy.PICK_RULES`; None: the policy's default), and so is `score_window`
    (`handfold.policy.pick_score`; None: the policy's default); other methods ignore them. Each
    configuration's runs are numbered from `first_run` (see `episode_specs`).
    """
    methods = [check_method(m) for m in methods]
    tasks = [check_task(t) for t in tasks]
    first_run = check_first_run(first_run)
    if pick_rule is not None:
        from ..policy import check_pick_rule

        check_pick_rule(pick_rule)
    if score_window is not None:
        from ..policy import check_score_window

        check_score_window(score_window)
    if not methods or not tasks:
        raise ValueError("give at least one method and one task")
    if isinstance(runs, Mapping):
        missing = [t for t in tasks if t not in runs]
        if missing or set(runs) - set(TASKS):
            raise ValueError(f"runs must give a number for each task run ({', '.join(tasks)}) and name no "
                             f"other task; got {dict(runs)}")
        runs_of = {t: runs[t] for t in tasks}
    else:
        runs_of = {t: runs for t in tasks}
    checkpoints = dict(checkpoints or {})
    unknown = set(checkpoints) - set(METHODS)
    if unknown:
        raise ValueError(f"checkpoints given for unknown methods {sorted(unknown)}; valid: {', '.join(METHODS)}")
    resolved = {m: resolve_checkpoint(m, checkpoints.get(m)) for m in methods}
    absolute = {m: (str(Path(p).resolve()) if p else None) for m, p in resolved.items()}
    plan = []
    for task in tasks:
        configs = task_configurations(task)
        if configurations is not None and task == "full":
            configs = tuple(configurations)
        for method in methods:
            rule, window = (pick_rule, score_window) if method == "picktoplace" else (None, None)
            specs = episode_specs(method, task, runs_of[task], configs, steps, seed, absolute[method], keep_images,
                                  rule, window, first_run)
            plan.append((task, method, configs, specs))
    started = time.perf_counter()
    records = run_episodes([s for *_, specs in plan for s in specs], workers, progress)
    wall = time.perf_counter() - started
    out: dict[str, dict[str, Evaluation]] = {t: {} for t in tasks}
    position = 0
    for task, method, configs, specs in plan:
        mine = records[position:position + len(specs)]
        position += len(specs)
        out[task][method] = Evaluation(method, task, mine, runs_of[task], configs, steps, seed, resolved[method],
                                       file_sha256(resolved[method]) if resolved[method] else None, wall,
                                       _pick_rule(method, pick_rule), _score_window(method, score_window), first_run)
    return out


def evaluate(method: str, task: str, runs: int = DEFAULT_RUNS, configurations: Sequence[int] | None = None,
             steps: int = DEFAULT_STEPS, seed: int = 0, checkpoint: str | Path | None = None,
             workers: int | None = None, progress: bool = True, keep_images: bool = False,
             pick_rule: str | None = None, score_window: int | None = None, first_run: int = 0) -> Evaluation:
    """One method on one task (see `evaluate_protocol`; a `pick_rule` or `score_window` needs method
    picktoplace; `first_run` numbers the runs from there)."""
    if pick_rule is not None and method != "picktoplace":
        raise ValueError(f"a pick rule is PickToPlace's; method {method!r} has none")
    if score_window is not None and method != "picktoplace":
        raise ValueError(f"a score window is PickToPlace's; method {method!r} has none")
    check_task(task)
    if configurations is not None and task != "full" and tuple(configurations) != (0,):
        raise ValueError(f"the {task} task has the single configuration 0, got {list(configurations)}")
    checkpoints = {method: checkpoint} if checkpoint is not None else None
    result = evaluate_protocol([method], [task], runs, configurations, steps, seed, checkpoints, workers,
                               progress, keep_images, pick_rule, score_window, first_run)
    return result[task][method]


def _pick_rule(method: str, rule: str | None) -> str | None:
    """The pick rule an evaluation of `method` ran with, by name (PickToPlace's only)."""
    if method != "picktoplace":
        return None
    if rule is None:
        from ..policy import DEFAULT_PICK_RULE

        return DEFAULT_PICK_RULE
    return rule


def _score_window(method: str, window: int | None) -> int | None:
    """The pick score window an evaluation of `method` ran with (PickToPlace's only)."""
    if method != "picktoplace":
        return None
    if window is None:
        from ..policy import SCORE_WINDOW

        return SCORE_WINDOW
    return int(window)


def save_evaluation(path: str | Path, evaluation: Evaluation) -> Path:
    """Write one evaluation's JSON document (`Evaluation.to_dict`) atomically."""
    from ..io import write_json_atomic

    return write_json_atomic(path, evaluation.to_dict())


def load_evaluation(path: str | Path) -> Evaluation:
    """Read back what `save_evaluation` wrote."""
    import json

    return Evaluation.from_dict(json.loads(Path(path).read_text()))


def protocol_document(results: dict[str, dict[str, Evaluation]], extra: dict | None = None) -> dict:
    """One JSON document for a whole protocol: every evaluation, and each task's table rows."""
    from .tables import table_rows

    return {"format": PROTOCOL_FORMAT, "version": VERSION, **(extra or {}),
            "tables": {task: table_rows(by_method, task) for task, by_method in results.items()},
            "evaluations": [e.to_dict() for by_method in results.values() for e in by_method.values()]}


def save_protocol(path: str | Path, results: dict[str, dict[str, Evaluation]], extra: dict | None = None) -> Path:
    """Write `protocol_document(results, extra)` atomically."""
    from ..io import write_json_atomic

    return write_json_atomic(path, protocol_document(results, extra))


def load_protocol(path: str | Path) -> dict[str, dict[str, Evaluation]]:
    """Read back what `save_protocol` wrote: task -> method -> Evaluation."""
    import json

    data = json.loads(Path(path).read_text())
    if data.get("format") != PROTOCOL_FORMAT:
        raise ValueError(f"{path} is not a {PROTOCOL_FORMAT} document (format {data.get('format')!r})")
    out: dict[str, dict[str, Evaluation]] = {}
    for doc in data["evaluations"]:
        e = Evaluation.from_dict(doc)
        out.setdefault(e.task, {})[e.method] = e
    return out
