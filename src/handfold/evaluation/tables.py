"""The paper's Tables I and II, reproduced from our evaluations, with the paper's numbers beside.

Rows follow the paper: per initial configuration and method, the successes (out of the runs), the
mean of the episodes' best IoU and of their ISC; then a mean row over the configurations. We add
what 15 episodes cannot hide: the success rate with its 95% Wilson interval.
"""

from __future__ import annotations

import math
import statistics
from typing import Mapping, Sequence

#: The paper's results (Tables I and II of "Learning Fabric Manipulation from Human Videos" /
#: foldingbyhand), as printed. Success is a count out of 5 runs per configuration (the "mean" row
#: is the mean count over the three configurations; the paper prints 4.334 for 13/3 = 4.333).
#: Table I, "Evaluation results from crumpled initial configuration": rows Human, PickToPlace
#: (Ours), Pick+Place for configurations 1-3 and the Mean. Table II, "Evaluation results from
#: smooth initial configuration": the same three rows, success and IoU only (no ISC). The paper
#: has no Random row (it is commented out of its baselines).
PAPER_RESULTS: dict = {
    "full": {
        "runs": 5,
        "human": {"configurations": [(5, 0.883, 0.98), (5, 0.876, 0.98), (5, 0.86, 0.982)],
                  "mean": (5, 0.873, 0.981)},
        "picktoplace": {"configurations": [(5, 0.843, 0.965), (4, 0.801, 0.958), (4, 0.811, 0.978)],
                        "mean": (4.334, 0.818, 0.967)},
        "pickplace": {"configurations": [(2, 0.752, 0.846), (0, 0.776, 0.851), (0, 0.684, 0.909)],
                      "mean": (0.667, 0.737, 0.869)},
    },
    "smooth": {
        "runs": 5,
        "human": {"configurations": [(5, 0.876, None)], "mean": (5, 0.876, None)},
        "picktoplace": {"configurations": [(4, 0.845, None)], "mean": (4, 0.845, None)},
        "pickplace": {"configurations": [(1, 0.622, None)], "mean": (1, 0.622, None)},
    },
}
#: z of a two-sided 95% interval.
Z_95 = 1.959963984540054


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a success rate (95% by default): sound at 0/n and n/n, unlike the
    normal approximation, which is what 5 or 15 episodes need."""
    if not (isinstance(trials, int) and trials >= 1):
        raise ValueError(f"trials must be an integer >= 1, got {trials!r}")
    if not (isinstance(successes, int) and 0 <= successes <= trials):
        raise ValueError(f"successes must be an integer in [0, {trials}], got {successes!r}")
    p = successes / trials
    denominator = 1 + z**2 / trials
    centre = (p + z**2 / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2)) / denominator
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends, not 1e-17 off
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def _paper(task: str, method: str, configuration: int | None) -> tuple:
    entry = PAPER_RESULTS.get(task, {}).get(method)
    if entry is None:
        return (None, None, None)
    if configuration is None:
        return entry["mean"]
    configs = entry["configurations"]
    return configs[configuration] if configuration < len(configs) else (None, None, None)


def _row(task: str, method: str, label: str, configuration: int | None, records: Sequence, configurations: int) -> dict:
    n = len(records)
    k = sum(r.success for r in records)
    low, high = wilson_interval(k, n)
    paper = _paper(task, method, configuration)
    return {"task": task, "configuration": "mean" if configuration is None else configuration,
            "method": method, "label": label, "episodes": n,
            "starts": len({(r.configuration, r.run) for r in records}),
            "runs": n // configurations if configuration is None else n,
            "successes": k / configurations if configuration is None else k,
            "success_rate": k / n, "success_low": low, "success_high": high,
            "iou": sum(r.iou for r in records) / n, "isc": sum(r.isc for r in records) / n,
            "paper_successes": paper[0], "paper_runs": PAPER_RESULTS.get(task, {}).get("runs"),
            "paper_iou": paper[1], "paper_isc": paper[2]}


def table_rows(evaluations: Mapping[str, object], task: str) -> list[dict]:
    """The rows of the paper's table for `task` from method -> `Evaluation`: per configuration, then
    the mean over configurations ("successes" there is the mean count per configuration, as the
    paper's; the interval pools all episodes)."""
    evaluations = {m: e for m, e in evaluations.items() if e.records}
    if not evaluations:
        raise ValueError("no evaluation with episodes to tabulate")
    wrong = sorted(m for m, e in evaluations.items() if e.task != task)
    if wrong:
        raise ValueError(f"evaluations of {wrong} are not of task {task!r}")
    configurations = sorted({r.configuration for e in evaluations.values() for r in e.records})
    rows = []
    for c in configurations:
        for method, e in evaluations.items():
            mine = e.for_configuration(c)
            if mine:
                rows.append(_row(task, method, e.label, c, mine, 1))
    for method, e in evaluations.items():
        used = len({r.configuration for r in e.records})
        rows.append(_row(task, method, e.label, None, e.records, used))
    return rows


def _number(value, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _count(value) -> str:
    if value is None:
        return "–"
    return str(int(value)) if float(value).is_integer() else f"{value:.3f}"


def format_table(rows: Sequence[dict], isc: bool = True) -> str:
    """A Markdown table of `table_rows`: ours beside the paper's (success count out of runs, the
    independent starts they came from, the rate with its 95% interval, IoU, ISC unless `isc` is
    False). Every run of the protocol starts from its own cloth (a full-task run is re-crumpled, a
    smooth or held-out one has its own seed), so each (configuration, run) is one start."""
    head = ["configuration", "method", "success (ours)", "starts", "rate [95% CI]", "success (paper)", "IoU (ours)",
            "IoU (paper)"] + (["ISC (ours)", "ISC (paper)"] if isc else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        config = "Mean" if r["configuration"] == "mean" else str(int(r["configuration"]) + 1)
        paper_success = "–" if r["paper_successes"] is None else f"{_count(r['paper_successes'])}/{r['paper_runs']}"
        cells = [config, r["label"], f"{_count(r['successes'])}/{r['runs']}", str(r["starts"]),
                 f"{r['success_rate']:.2f} [{r['success_low']:.2f}, {r['success_high']:.2f}]", paper_success,
                 _number(r["iou"]), _number(r["paper_iou"])]
        if isc:
            cells += [_number(r["isc"]), _number(r["paper_isc"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def smoothing_rows(evaluations: Mapping[str, object], coverage: float = 0.9) -> list[dict]:
    """How each method smooths a crumpled cloth: per method, over the actions an episode takes
    before its coverage first reaches `coverage` (all of them when it never does), the mean coverage
    gained per action and the share of actions that lose more than 0.02; and how many episodes reach
    `coverage`, after how many actions (median). A method that folds before the cloth is smooth
    shows up here as a loss, and an action the world refused as a gain of 0. This is where the full
    task is won or lost: folding starts from a smooth cloth."""
    rows = []
    for method, e in evaluations.items():
        gains, reached = [], []
        for r in e.records:
            cov = [s.coverage for s in r.steps]
            hit = next((k for k, c in enumerate(cov) if c >= coverage), None)
            end = len(cov) - 1 if hit is None else hit
            gains += [b - a for a, b in zip(cov[:end], cov[1:end + 1])]
            if hit is not None:
                reached.append(hit)
        n = len(e.records)
        rows.append({"method": method, "label": e.label, "episodes": n, "coverage": coverage,
                     "actions": len(gains), "gain_per_action": sum(gains) / len(gains) if gains else None,
                     "losing_share": sum(g < -0.02 for g in gains) / len(gains) if gains else None,
                     "reached": len(reached),
                     "median_actions_to_reach": statistics.median(reached) if reached else None})
    return rows


def format_smoothing(rows: Sequence[dict]) -> str:
    """A Markdown table of `smoothing_rows`."""
    if not rows:
        return ""
    c = rows[0]["coverage"]
    head = ["method", f"coverage gained per action (until {c:g})", "actions losing > 0.02",
            f"episodes reaching {c:g}", "actions to reach it (median)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        share = "–" if r["losing_share"] is None else f"{r['losing_share']:.2f}"
        lines.append("| " + " | ".join([r["label"], _number(r["gain_per_action"]), share,
                                         f"{r['reached']}/{r['episodes']}",
                                         _count(r["median_actions_to_reach"])]) + " |")
    return "\n".join(lines)


def compare_learned(evaluations: Mapping[str, object], label: str = "") -> str:
    """One sentence on one task: PickToPlace against Pick+Place, successes with their 95% Wilson
    intervals and whether those intervals separate the two (the only claim the counts support), and
    the mean IoUs. `evaluations`: method -> Evaluation of that task; `label` names the task."""
    prefix = f"{label}: " if label else ""
    if not {"picktoplace", "pickplace"} <= set(evaluations):
        return f"{prefix}needs both learned methods (picktoplace and pickplace)"
    ours, base = evaluations["picktoplace"], evaluations["pickplace"]
    (lo_o, hi_o), (lo_b, hi_b) = ours.success_interval, base.success_interval
    relation = ("above, with intervals that do not overlap" if lo_o > hi_b else
                "below, with intervals that do not overlap" if hi_o < lo_b else
                "not separable from it at this number of episodes (the intervals overlap)")
    return (f"{prefix}PickToPlace {ours.successes}/{len(ours.records)} [{lo_o:.2f}, {hi_o:.2f}] vs "
            f"Pick+Place {base.successes}/{len(base.records)} [{lo_b:.2f}, {hi_b:.2f}]: {relation}; "
            f"IoU {ours.iou_mean:.3f} vs {base.iou_mean:.3f}")
