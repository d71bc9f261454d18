"""`handfold.evaluation`: the paper's evaluation protocol, closed-loop in the cloth world (notebook 04).

    evaluate("picktoplace", "full")        # 3 configurations x 5 runs, 15 steps -> Evaluation
    evaluate_protocol()                     # every method on every task, in one pool of workers

The pieces, one job each:

- `methods`: the methods an episode runs (Human, PickToPlace, Pick+Place, Random) and their checkpoints;
- `protocol`: tasks, initial states, seeded episodes, parallel runs, `Evaluation` and its JSON;
- `tables`: the paper's Tables I and II with its own numbers beside (`PAPER_RESULTS`), Wilson intervals,
  and how fast each method smooths a crumpled cloth (`smoothing_rows`);
- `figures`: metrics over an episode, a gallery of initial and best states, the baseline's failure (matplotlib);
- `ablations`: dataset and training variants one parameter away (negatives, augmentation, ground-truth
  actions, number of demonstrations), trained and evaluated;
- `diagnostics`: the place PickToPlace predicts given the demonstrated pick, per phase, on the
  training and the held-out demonstrations (where the place prediction holds).
"""

from .diagnostics import (FOLD_MOVE_PX, PHASES, WITHIN_PX, action_phases, format_human_pick_rows, format_place_rows,
                          human_pick_rows, place_given_pick, place_rows)
from .methods import (CHECKPOINT_DIR, LEARNED_METHODS, METHOD_LABELS, METHODS, PAPER_METHODS, Actor, HumanPickActor,
                      PolicyActor, check_method, default_checkpoint, load_policy, make_actor, policy_record,
                      resolve_checkpoint)
from .protocol import (DEFAULT_RUNS, DEFAULT_STEPS, HELDOUT_SEED, SMOOTH_SEED, TASK_LABELS, TASKS, EpisodeRecord, EpisodeSpec,
                       Evaluation, StepRecord, check_task, episode_seed, episode_specs, evaluate, evaluate_protocol,
                       initial_state, load_evaluation, load_protocol, protocol_document, run_episode, run_episodes,
                       save_evaluation, save_protocol, summarize, task_configurations)
from .tables import (PAPER_RESULTS, compare_learned, format_smoothing, format_table, smoothing_rows, table_rows,
                     wilson_interval)

__all__ = [
    "Actor", "CHECKPOINT_DIR", "DEFAULT_RUNS", "DEFAULT_STEPS", "EpisodeRecord", "EpisodeSpec", "Evaluation", "HumanPickActor",
    "LEARNED_METHODS", "METHODS", "METHOD_LABELS", "PAPER_METHODS", "PAPER_RESULTS", "PHASES", "PolicyActor",
    "FOLD_MOVE_PX", "HELDOUT_SEED", "SMOOTH_SEED", "StepRecord", "TASKS", "TASK_LABELS", "WITHIN_PX", "action_phases",
    "check_method", "check_task", "compare_learned",
    "default_checkpoint", "episode_seed", "episode_specs", "evaluate", "evaluate_protocol", "format_human_pick_rows",
    "format_place_rows", "format_smoothing", "format_table", "human_pick_rows", "initial_state", "load_evaluation",
    "load_policy", "load_protocol", "make_actor", "place_given_pick", "place_rows", "policy_record", "protocol_document",
    "resolve_checkpoint", "run_episode", "run_episodes", "save_evaluation", "save_protocol", "smoothing_rows",
    "summarize", "table_rows", "task_configurations", "wilson_interval",
]
