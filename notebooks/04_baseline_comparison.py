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
# # 04 · The baseline comparison: the paper's evaluation, closed-loop
#
# Notebook 03 trained **PickToPlace**: the place is predicted *given* a pick, and the policy tries
# every pick on the cloth. The paper compares it with **Pick+Place**, the same network body with two
# output maps (pick, place) read off the observation alone, trained on the same data with the same
# budget; a pick predicted off the cloth is moved to the nearest cloth pixel. Its place does not know
# which pick was chosen. This notebook runs the paper's evaluation protocol in the cloth world and
# reproduces its Tables I and II:
#
# 1. the protocol: tasks, initial configurations, metrics, seeds;
# 2. the runs: every method, every configuration, in parallel processes;
# 3. Table I from crumpled (the three configurations, and a second group from held-out crumpled
#    starts), the paper's numbers beside ours, with a 95% interval on each success rate (15 episodes
#    are few), and how each method smooths;
# 4. Table II from smooth;
# 5. the metrics over a successful and a failed episode (the paper's metric plot);
# 6. a gallery of initial and best states per method;
# 7. the baseline's typical failure, a pick and a place that do not correspond, next to PickToPlace's
#    choice on the same observation;
# 8. where PickToPlace falls short: its place prediction, given the demonstrator's own picks, and
#    its pick score (the paper's peak against the default window);
# 9. what more demonstrations buy (a curve the paper could not afford to measure);
# 10. what the comparison shows about conditioning the place on the pick.
#
# Methods: **Human** (the seeing demonstrator, the world's stand-in for the paper's person: it acts on
# the camera's depth and IR frames alone, and it made the demonstrations the networks learned from),
# **PickToPlace**, **Pick+Place**, and **Random** (a random pick on the cloth, a random place in the
# workspace), a floor the paper left out. The privileged planner that reads the simulator's particles
# can be added as the method `oracle`, for comparison.

# %% tags=["parameters"]
output_dir = "../outputs"
methods = ["human", "picktoplace", "pickplace", "random"]
tasks = ["full", "smooth", "heldout"]
configurations = [0, 1, 2]  # the full task's initial configurations (the paper: three)
runs = 5                    # full task: runs per configuration (the paper: 5); more narrows the intervals
smooth_runs = 30            # smooth task: runs of its one configuration (the paper: 5; see section 1)
heldout_runs = 20           # held-out task: crumpled starts, one seed each, that no demonstration used
steps = 15                  # actions per episode (the paper: 15)
workers = 2                 # episodes run in parallel processes
seed = 0
checkpoints = {"picktoplace": "../data/checkpoints/picktoplace.pt", "pickplace": "../data/checkpoints/pickplace.pt"}
human_pick_runs = 2         # section 8: full-task runs per configuration with the demonstrator's picks (0: skip)
peak_score_runs = 20        # section 8: held-out starts PickToPlace also runs with the paper's peak pick score (0: skip)
handover_runs = 20          # section 8: held-out starts handed over at the fold each way, and on the teacher's pull picks (0: skip)
dataset_dir = None          # section 8: if None, notebook 02's dataset in output_dir, built from `diagnostic_episodes` if missing
diagnostic_episodes = "../data/episodes/*.json"  # section 8: what the dataset is built from if missing
diagnostic_actions = None   # section 8: actions per split scored given their demonstrated pick (None: all)
demonstrations_curve = "../data/evaluations/demonstrations.json"  # section 9: made by benchmarks/demonstrations.py

# %%
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from handfold.evaluation import (METHOD_LABELS, PAPER_RESULTS, SMOOTH_SEED, TASK_LABELS, compare_learned,
                                 evaluate_protocol, format_smoothing, format_table, initial_state, load_policy,
                                 protocol_document, resolve_checkpoint, smoothing_rows, table_rows)
from handfold.evaluation import figures
from handfold.io import write_json_atomic
from handfold.models import CheckpointError
from handfold.world import ClothWorld

out = Path(output_dir)
out.mkdir(parents=True, exist_ok=True)
available = {}
for method in methods:
    try:
        available[method] = resolve_checkpoint(method, checkpoints.get(method))
    except CheckpointError as err:  # a learned method whose checkpoint is not there is left out, loudly
        print(f"leaving out {METHOD_LABELS[method]}: {err}")
methods = [m for m in methods if m in available]
checkpoints_used = {m: p for m, p in available.items() if p is not None}
print("methods:", [METHOD_LABELS[m] for m in methods], "| checkpoints:", checkpoints_used)

# %% [markdown]
# ## 1. The protocol
#
# **Tasks** (the paper's "Tasks"). *Full*: start from one of three fixed crumpled configurations;
# before each run a person re-creates it approximately, which here is the configuration's crumple
# re-done with small variations, then a small shift and turn
# (`handfold.world.evaluation_configuration`); 5 runs each, 15 steps. Each run is its own heap (not a
# rigid copy of the first), so the 15 runs are 15 independent starts, three groups of near neighbours.
# *Held-out*: `heldout_runs` = 20 crumpled starts, each from its own seed that no demonstration, tuning
# run or benchmark used: the same task on cloths nobody chose. *Smooth initial*: start from a flat
# cloth, to see folding on its own. The paper ran it 5 times; we run it `smooth_runs` = 30 times by
# default. Five runs cannot tell a method that folds half the time from one that never does: 0/5 has
# the 95% interval [0, 0.43]. Section 4 shows what the paper's first 5 runs alone would have said.
#
# **An episode**: measure the start; then 15 times observe (the camera frame through the same
# observation function as the dataset: workspace crop, IR mask, height above the table, 64x64),
# decide, pick and place, let the cloth settle, measure. Human stops once it has folded twice.
# Human sees the same noisy camera frame as the learned policies.
#
# **Metrics** (the paper's "Metrics"), per step on the top-down cloth mask: *coverage* (mask area
# over the flat cloth's) and *IoU* with the goal triangle after the best translation and rotation.
# Per episode: *IoU* = the best over the steps, *ISC* = the best coverage, and *success*: the paper
# judged "the triangle reached by folding the smoothed square twice, at most one minor defect" by
# eye; here the stand-in `handfold.world.is_success` at the best-IoU step (IoU >= 0.80, coverage
# <= 0.35, and each pair of opposite corners together, since a crumpled heap can have a triangle's
# outline).
#
# **Seeds**: an episode's seed depends on (seed, task, configuration, run), not on the method, so all
# methods start from the same cloth seen through the same camera noise; the same parameters give the
# same JSON, in one process or many.
#
# The three crumpled configurations (run 0) and a smooth start, as the camera sees them:

# %%
world = ClothWorld(seed=seed)
starts = [("full", c) for c in configurations] + [("smooth", 0)]
fig, ax = plt.subplots(1, len(starts), figsize=(3 * len(starts), 3))
for a, (task, c) in zip(np.atleast_1d(ax), starts):
    world.set_state(initial_state(world, task, c, 0))
    m = world.measure()
    a.imshow(world.camera.crop(world.render(noise=False).rgb))
    a.set_title(f"{task} {c + 1}: coverage {m.coverage:.2f}, IoU {m.iou:.2f}", fontsize=9)
    a.axis("off")
plt.tight_layout(); plt.show()

# %% [markdown]
# ## 2. The runs
#
# Every method on every task, all episodes in one pool of `workers` processes (the longest, Human's,
# first). From the shell, one method and task at a time:
# `handfold evaluate --method picktoplace --task full --runs 5 --json OUT`.

# %%
started = time.perf_counter()
results = evaluate_protocol(methods, tasks, runs={"full": runs, "smooth": smooth_runs, "heldout": heldout_runs},
                            configurations=configurations,
                            steps=steps, seed=seed, checkpoints=checkpoints_used, workers=workers, keep_images=True)
wall = time.perf_counter() - started
episodes = sum(len(e.records) for by_method in results.values() for e in by_method.values())
print(f"{episodes} episodes in {wall:.0f} s with {workers} workers")
for task, by_method in results.items():
    for method, e in by_method.items():
        low, high = e.success_interval
        print(f"{task:6s} {METHOD_LABELS[method]:12s} success {e.successes}/{len(e.records)} "
              f"[{low:.2f}, {high:.2f}]  IoU {e.iou_mean:.3f}  ISC {e.isc_mean:.3f}")

# %% [markdown]
# ## 3. Table I: from crumpled
#
# Per configuration and the mean, as the paper's Table I: successes out of the runs (the mean row:
# the mean count per configuration, as the paper prints it), our success rate with its 95% Wilson
# interval, the mean best IoU and the mean ISC; the paper's numbers beside. The paper had no Random.
# Every run is an independent start (the `starts` column), so the intervals count episodes.

# %%
if "full" in results:
    display(Markdown(format_table(table_rows(results["full"], "full"))))

# %% [markdown]
# The second group of Table I: the held-out crumpled starts, one episode each. The three fixed
# configurations could happen to suit a method; these say whether the figures above hold on cloths
# nobody picked.

# %%
if "heldout" in results:
    display(Markdown(format_table(table_rows(results["heldout"], "heldout"))))

# %% [markdown]
# Where the full task is won or lost: folding starts from a smooth cloth, so first the crumpled
# cloth must be smoothed. Below, per method, the actions each episode takes before its coverage first
# reaches 0.9 (all of them when it never does): the coverage they gain on average, the share that
# lose more than 0.02 (a move that rumples the cloth, or a fold made too early), and how many
# episodes get there. The demonstrator pulls the cloth's outline out into the gaps of a square it
# fits to the mask; the learned policy has to imitate that from the few dozen smoothing moves of its
# ten demonstrations.

# %%
if "full" in results:
    display(Markdown(format_smoothing(smoothing_rows(results["full"]))))
    figures.plot_coverage_curves(results["full"]); plt.show()

# %% [markdown]
# ## 4. Table II: from smooth
#
# The paper reports success and IoU only here (a smooth start has coverage ~1 already).

# %%
if "smooth" in results:
    display(Markdown(format_table(table_rows(results["smooth"], "smooth"), isc=False)))

# %% [markdown]
# What the paper's 5 runs would have reported: each method's successes in runs 0-4 against all runs.
# A 5-run count can sit far from the rate that more runs reveal.

# %%
if "smooth" in results:
    for method, e in results["smooth"].items():
        first = [r for r in e.records if r.run < 5]
        print(f"{METHOD_LABELS[method]:12s} runs 0-4: {sum(r.success for r in first)}/{len(first)}   "
              f"all {len(e.records)} runs: {e.successes}/{len(e.records)} ({e.success_rate:.2f})")

# %% [markdown]
# ## 5. Metrics over an episode
#
# The paper's metric plot: a successful and a failed episode of PickToPlace from the same initial
# configuration (where there is one with both; if PickToPlace never succeeded, the success shown is
# Human's), the step of best IoU marked. Coverage rises while
# the cloth is smoothed (the ISC is its best so far), then drops as the folds stack the layers,
# while the IoU with the goal triangle climbs. The paper's failure folded before the cloth was smooth:
# look for a coverage that never reached ~0.95 before it dropped.

# %%
shown_method = "picktoplace" if "picktoplace" in methods else methods[0]
task = "full" if "full" in results else tasks[0]
human = results[task]["human"].records if "human" in results[task] else []
success, failure = figures.success_and_failure(results[task][shown_method].records, fallback=human)
print("success:", None if success is None else (success.configuration, success.run),
      "| failure:", None if failure is None else (failure.configuration, failure.run))
if success is not None or failure is not None:
    figures.plot_episode_metrics([success, failure]); plt.show()

# %% [markdown]
# ## 6. Gallery: start and best state per method
#
# For each method and task, its best episode: the start and the step of best IoU.

# %%
figures.plot_gallery(results); plt.show()

# %% [markdown]
# ## 7. The baseline's typical failure
#
# On a smooth cloth every corner is a good pick and a good place, but **given** a pick only the
# opposite corner is a good place. Pick+Place reads the pick off one map and the place off another,
# so it can pick one corner and place on a neighbouring one; PickToPlace asks, for every pick, where
# that pick should go. On each smooth start we let both choose a first action and score it by how well
# the cloth matches the ideal first fold (the big triangle) after it, then show the observation
# where the two differ most: the baseline's pick map and place map (top), PickToPlace's score of each
# pick it tried (its search scores a coarse grid, then refines around the best) and the place map of
# its chosen pick (bottom).

# %%
fold_summary = None
if {"picktoplace", "pickplace"} <= set(checkpoints_used):
    policies = {m: load_policy(m, checkpoints_used[m]) for m in ("pickplace", "picktoplace")}
    smooth_states = [initial_state(world, "smooth", 0, r) for r in range(max(runs, 3))]
    examples = figures.first_fold_examples(world, smooth_states, policies)
    gaps = [ex["picktoplace"]["fold_iou"] - ex["pickplace"]["fold_iou"] for ex in examples]
    ex = examples[int(np.argmax(gaps))]
    figures.plot_correspondence(ex["observation"], ex["pickplace"]["action"].decision,
                                ex["picktoplace"]["action"].decision, ex["pickplace"]["fold_iou"],
                                ex["picktoplace"]["fold_iou"]); plt.show()
    fold_summary = {m: [float(e[m]["fold_iou"]) for e in examples] for m in policies}
    for m, values in fold_summary.items():
        print(f"{METHOD_LABELS[m]:12s} first-fold IoU on {len(values)} smooth starts: mean {np.mean(values):.3f} "
              f"(corner on the opposite corner ~0.95; on a neighbouring corner ~0.73; untouched ~0.51)")
else:
    print("needs both learned methods; left out")

# %% [markdown]
# ## 8. Where PickToPlace falls short of the paper
#
# PickToPlace has two halves: a **place** predicted for a pick, and the **pick rule** (the pick
# whose place map holds the most probability near its best place). Three measurements tell which
# half fails, and on which moves.
#
# **The demonstrator's pick, the network's place** (the diagnostic method `human_pick`, not one of the
# paper's): in each full-task episode the demonstrator chooses its next action on the camera frame,
# the network is given that pick (seen through the camera) and chooses the place. If this does no
# better than PickToPlace, the pick rule is not what loses the task. From the shell:
# `handfold evaluate --method human_pick --task full --runs 5 --json OUT`.

# %%
from handfold.evaluation import evaluate, format_human_pick_rows, human_pick_rows

human_pick = None
if human_pick_runs and "picktoplace" in checkpoints_used and "full" in results:
    human_pick = evaluate("human_pick", "full", runs=human_pick_runs, configurations=configurations, steps=steps,
                          seed=seed, checkpoint=checkpoints_used["picktoplace"], workers=workers)
    compared = {m: results["full"][m] for m in ("human", "picktoplace") if m in results["full"]}
    compared["human_pick"] = human_pick
    display(Markdown(format_table(table_rows(compared, "full"))))
    display(Markdown(format_human_pick_rows(human_pick_rows(human_pick))))
else:
    print("left out (human_pick_runs = 0, no PickToPlace checkpoint, or no full task)")

# %% [markdown]
# The second table compares, action by action, the network's place with the place the demonstrator
# meant for the same pick on the same cloth, by phase. The demonstrator's smoothing pulls take the
# outline next to the largest gap of the square it fits to the cloth's mask 8 cm straight out along
# the outline's normal; the folds lay a corner on the opposite one. Read the last column with it: a pick the network scores near 0 is one it treats as
# a negative (trained towards an empty place map), so the argmax of its map says little; the network
# has learned neither that the pick is good nor where it goes.
#
# **On the demonstrations themselves**: the same question without the closed loop. Every
# demonstrated action of the dataset (its unaugmented observation), training and held-out, gets its
# demonstrated pick; we measure how far the predicted place lands from the demonstrated one, and
# how the pick rule sees that pick (its score, and the share of the cloth's picks scoring higher: a
# share near 0 means the policy would choose it; well above 0, the network treats it as it was taught
# to treat the negative picks). The table's columns "own choice" are the network's whole decision on
# the same view (every cloth pixel scored, as the policy picks): how far its pick lies from the
# demonstrated one, and the share of actions it answers with the other kind of move (a fold-like move,
# over `FOLD_MOVE_PX` = 20 px, on a smoothing pull; a shorter one on a fold). The place given the pick
# can be right while this choice is wrong, and the choice is what the closed loop runs on. The phase
# is read off the order of the actions: a demonstration's last two are its folds
# (`handfold.evaluation.diagnostics`). The split into training and held-out
# actions is the checkpoint's only on the dataset it was trained on; a dataset with another content
# hash is warned about.

# %%
from handfold.dataset import load_or_build_dataset
from handfold.evaluation import WITHIN_PX, format_place_rows, place_given_pick, place_rows
place_summary = None
if "picktoplace" in checkpoints_used:
    target = Path(dataset_dir) if dataset_dir else out / "dataset"
    counts = load_or_build_dataset(target, diagnostic_episodes).manifest["counts"]
    print(f"dataset {target}: {counts['train']['actions']} training and {counts['validation']['actions']} "
          "held-out actions (the shipped checkpoint was trained on notebook 02's default build)")
    place_results = place_given_pick(checkpoints_used["picktoplace"], target, limit=diagnostic_actions,
                                     pickplace=checkpoints_used.get("pickplace"))
    place_summary = place_rows(place_results)
    display(Markdown(format_place_rows(place_summary)))
    figures.plot_place_given_pick(checkpoints_used["picktoplace"], target, place_results); plt.show()
    by = {(r["split"], r["phase"]): r for r in place_summary}
    for phase in ("smooth", "fold1", "fold2"):
        if ("train", phase) in by and ("validation", phase) in by:
            t, v = by["train", phase], by["validation", phase]
            print(f"{phase:6s}: place within {WITHIN_PX:g} px of the demonstrated one: training {t['within']:.2f}, "
                  f"held out {v['within']:.2f}; median error {t['place_error_px']:.1f} -> {v['place_error_px']:.1f} px; "
                  f"own choice the other kind of move: training {t['choice_other_kind']:.2f}, "
                  f"held out {v['choice_other_kind']:.2f}")

# %% [markdown]
# How to read it. Training rows show what the network fitted; validation rows, demonstrations it
# never saw, show what it learned. The demonstrator's places follow from what the camera shows (a
# fold lays a corner on the opposite one; a smoothing pull takes the outline 8 cm out along its
# normal), so they can be learned from the depth image; a place that generalises for folds but not for
# smoothing says that a few dozen pulls in ten demonstrations were too few to learn the pull from, or
# that the pick's place depends on more of the image than the network takes in. A closed-loop
# `human_pick` no better than PickToPlace says the same from the other side: even given the right
# pick, the place is wrong, and more so on the states the policy's own moves lead to.

# %% [markdown]
# **The pick score.** The policy ranks a pick by the mean place probability over the best 9 x 9
# square of its place map (`handfold.policy.pick_score`); the paper ranked it by the map's single
# highest pixel. A short pull's place is sharper than a fold's across the cloth, so by the peak a
# pull outscores a fold the network finds as likely, and a lone bright pixel can win too. The cell
# runs PickToPlace with the paper's peak (`score_window=1`) from the first held-out starts and sets it
# beside the default from the same starts.

# %%
from handfold.evaluation import summarize, wilson_interval
from handfold.policy import PEAK_WINDOW, SCORE_WINDOW

peak_score = None
if peak_score_runs and "picktoplace" in checkpoints_used and "heldout" in results:
    shown = min(peak_score_runs, len(results["heldout"]["picktoplace"].records))
    peak_score = evaluate("picktoplace", "heldout", runs=shown, steps=steps, seed=seed,
                          checkpoint=checkpoints_used["picktoplace"], workers=workers, score_window=PEAK_WINDOW)
    rows = ["| pick score | successes | 95% interval | IoU | ISC |", "|---|---|---|---|---|"]
    for name, records in ((f"best {SCORE_WINDOW} x {SCORE_WINDOW} mean (the default)",
                           results["heldout"]["picktoplace"].records[:shown]),
                          ("peak (the paper's)", peak_score.records)):
        s = summarize(records)
        low, high = wilson_interval(s["successes"], s["episodes"])
        rows.append(f"| {name} | {s['successes']}/{s['episodes']} | [{low:.2f}, {high:.2f}] | "
                    f"{s['iou_mean']:.3f} | {s['isc_mean']:.3f} |")
    display(Markdown("\n".join(rows)))
else:
    print("left out (peak_score_runs = 0, no PickToPlace checkpoint, or no held-out task)")

# %% [markdown]
# **Which half of the task: handing over at the fold.** A full task is smoothing, then two folds.
# Two more diagnostics split it there. In `human_fold` PickToPlace smooths until it decides its first
# fold-like move (longer than 20 px); that move is not made, and the demonstrator folds twice from
# there. In `human_smooth` the demonstrator smooths until it would fold, and PickToPlace does the
# rest. If handing the folds to the demonstrator adds successes, PickToPlace's folds are what fail;
# if handing it the smoothing does, its smoothing is. A third, `human_pick_smooth`, splits the
# smoothing itself: the demonstrator picks every pull and PickToPlace places it, and the
# demonstrator decides when to fold and folds, so only the pulls' places are the network's. All
# three run from the first held-out starts, the ones PickToPlace and the Human ran above. From the
# shell: `handfold evaluate --method human_smooth --task heldout --runs 20 --json OUT`.

# %%
handover = {}
if handover_runs and "picktoplace" in checkpoints_used and "heldout" in results:
    shown = min(handover_runs, len(results["heldout"]["picktoplace"].records))
    for method in ("human_fold", "human_smooth", "human_pick_smooth"):
        handover[method] = evaluate(method, "heldout", runs=shown, steps=steps, seed=seed,
                                    checkpoint=checkpoints_used["picktoplace"], workers=workers)
    rows = ["| who smooths, who folds | successes | 95% interval | IoU | ISC |", "|---|---|---|---|---|"]
    alone = {m: results["heldout"][m].records[:shown] for m in ("picktoplace", "human") if m in results["heldout"]}
    named = [("PickToPlace, PickToPlace", alone.get("picktoplace")), ("PickToPlace, Human", handover["human_fold"].records),
             ("Human, PickToPlace", handover["human_smooth"].records),
             ("Human's picks and PickToPlace's places, Human", handover["human_pick_smooth"].records),
             ("Human, Human", alone.get("human"))]
    for name, records in named:
        if records:
            s = summarize(records)
            low, high = wilson_interval(s["successes"], s["episodes"])
            rows.append(f"| {name} | {s['successes']}/{s['episodes']} | [{low:.2f}, {high:.2f}] | "
                        f"{s['iou_mean']:.3f} | {s['isc_mean']:.3f} |")
    display(Markdown("\n".join(rows)))
    handed = [next((s.coverage for s, after in zip(r.steps, r.steps[1:]) if after.action and after.action.get("by") == "human"),
                   None) for r in handover["human_fold"].records]
    handed = [c for c in handed if c is not None]
    if handed:
        print(f"human_fold: PickToPlace handed the folds over at coverage {np.median(handed):.2f} "
              f"(median of {len(handed)} episodes; the world's coverage, as in the tables)")
else:
    print("left out (handover_runs = 0, no PickToPlace checkpoint, or no held-out task)")

# %% [markdown]
# On the shipped checkpoint, from the 40 held-out starts 140-179 (docs/design.md, section 6),
# PickToPlace alone succeeded 7 times, with the demonstrator's folds 8 times, with the
# demonstrator's smoothing 19 times, and with the demonstrator's picks for its pulls (and its folds)
# 11 times; from the 20 starts here, 9, 6, 12 and 3 times. The demonstrator's folds do not rescue
# PickToPlace's smoothing, while PickToPlace folds about half of the cloths the demonstrator
# smoothed: what it lacks from crumpled is smoothing. It hands over at a coverage near 0.8, and from
# there even the demonstrator's folds rarely succeed. Even on the teacher's picks its places do not
# smooth well enough: about once an episode it carries a pull across the cloth. (On the 20 starts
# here the teacher's picks do worse than PickToPlace's own, 3 against 9; on 140-179, better, 11
# against 7: 20 or 40 starts cannot rank two ways of smoothing this close.)

# %% [markdown]
# ## 9. More demonstrations
#
# Recordings cost nothing here, so we can ask what the paper could not: does PickToPlace get better
# with more demonstrations? `benchmarks/demonstrations.py` records more demonstrations with the same
# seeing demonstrator (crumpled seeds 100 on, used nowhere else), tracks them with MediaPipe, and
# trains one network per count on the first 5, 10, 20 and 40 of them, with one recipe (the shipped
# network at 4,000 steps) and the same five held-out validation demonstrations for every point. Each
# network is then scored as in section 8 (the place given the demonstrated pick) and in closed loop
# on the smooth task and on held-out crumpled starts. That is a training run and two evaluations per
# point, about an hour on two cores, so the course ships the result (`data/evaluations/`) and plots
# it here. The shipped curve was measured with the paper's peak pick score (`score_window=1`), before
# the window became the policy's default; the benchmark now records which score each point ran with.

# %%
import json

curve_path = Path(demonstrations_curve)
curve = json.loads(curve_path.read_text()) if curve_path.exists() else None
if curve is not None:
    figures.plot_demonstration_curve(curve); plt.show()
    for p in curve["points"]:
        print(f"{p['demonstrations']:3d} demonstrations ({p['train_actions']} actions, kept step {p['best_step']}): "
              + ", ".join(f"{task} {p[task]['successes']}/{p[task]['episodes']}" for task in ("smooth", "heldout") if task in p)
              + "; held-out place within 3 px: "
              + ", ".join(f"{k} {v:.2f}" for k, v in p["place_within_3px"].items()))
else:
    print(f"no curve at {curve_path}: make it with `python benchmarks/demonstrations.py --json {curve_path}`")


# %% [markdown]
# Read it with the training budget in mind: every point trains for the same 4,000 steps, so the
# network with 40 demonstrations sees each of its actions a quarter as often as the one with 10, and
# more demonstrations can only help once the training is long enough to use them (docs/design.md,
# section 6). In the shipped curve they do not: from 10 to 40 demonstrations the held-out smoothing
# place stays near half within 3 px, the crumpled starts stay at 2 of 10 with the smoothing no
# better, and the smooth starts drop, since the folds are seen less often. On the right, each fold
# phase has five held-out actions, so its share moves in steps of 0.2; on the left, ten starts a
# point give wide intervals, and networks trained alike on the same data can differ by several
# successes.

# %% [markdown]
# ## 10. What the comparison shows
#
# Read the tables with their intervals: with 15 episodes a success rate of 13/15 has a 95% interval
# of about [0.62, 0.96], and 2/15 about [0.04, 0.38]; two methods differ only where their intervals
# barely overlap. The cell below states what this run found. Three things to look for:
#
# - **Conditioning the place on the pick** is what the baseline lacks. Both networks see the same
#   observation and were trained on the same actions for the same number of steps; the baseline's
#   maps may each be right (a plausible pick, a plausible place) and the pair still wrong, which the
#   first-fold comparison above measures on smooth cloths directly.
# - **Smoothing versus folding**: the ISC column says how well each method smoothed; Table II
#   isolates folding from a smooth start. A method that smooths well but fails Table II fails at
#   correspondence, not at perception.
# - **IoU alone flatters a heap**: Random reaches a sizeable IoU by crumpling the cloth into a compact
#   blob whose outline matches the small triangle; success needs the corners folded together, which
#   is why success, not IoU, is the headline.
#
# To see which ingredient matters, `handfold ablate` (see `handfold ablate -h`) trains and evaluates
# variants one parameter away: no negatives, no augmentation, ground-truth instead of tracked actions,
# and 5 / 10 demonstrations; they take a training run each, so they are not run here.

# %%
for task in results:
    print(compare_learned(results[task], TASK_LABELS[task]))

# %%
summary = protocol_document(results, {
    "parameters": {"methods": methods, "tasks": tasks, "configurations": configurations, "runs": runs,
                   "smooth_runs": smooth_runs, "heldout_runs": heldout_runs, "human_pick_runs": human_pick_runs, "peak_score_runs": peak_score_runs, "handover_runs": handover_runs, "diagnostic_actions": diagnostic_actions,
                   "steps": steps, "workers": workers, "seed": seed, "checkpoints": checkpoints_used},
    "wall_s": wall, "paper": PAPER_RESULTS, "first_fold_iou": fold_summary,
    "human_pick": None if human_pick is None else {k: v for k, v in human_pick.to_dict().items() if k != "records"},
    "human_pick_phases": None if human_pick is None else human_pick_rows(human_pick),
    "peak_score": None if peak_score is None else {k: v for k, v in peak_score.to_dict().items() if k != "records"},
    "handover": {m: {k: v for k, v in e.to_dict().items() if k != "records"} for m, e in handover.items()},
    "place_given_pick": place_summary,
    "demonstrations_curve": None if curve is None else {"path": str(curve_path), "points": curve["points"]},
    "verdicts": {task: compare_learned(results[task], TASK_LABELS[task]) for task in results}})
write_json_atomic(out / "04_baseline_comparison.json", summary)
print("wrote", out / "04_baseline_comparison.json")
