"""The `handfold` command line: thin wrappers around the pipeline's stages.

    handfold course --out outputs        run every course notebook headless (papermill)
    handfold demonstrate --seed 3        one scripted demonstration in the cloth world
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _course(args: argparse.Namespace) -> int:
    import papermill

    notebooks = sorted(Path(args.notebooks).glob("[0-9][0-9]_*.ipynb"))
    if not notebooks:
        print(f"no numbered notebooks found in {args.notebooks!r}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for nb in notebooks:
        start = time.time()
        print(f"[course] running {nb.name} ...", flush=True)
        papermill.execute_notebook(str(nb), str(out / nb.name), kernel_name="python3",
                                   parameters={"output_dir": str(out)}, cwd=str(nb.parent), progress_bar=False)
        print(f"[course] {nb.name} done in {time.time() - start:.0f} s -> {out / nb.name}", flush=True)
    return 0


def _demonstrate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .world import ClothWorld, ScriptedDemonstrator, crumpled, is_success

    world = ClothWorld(seed=args.seed)
    world.set_state(crumpled(world, args.seed))
    demo = ScriptedDemonstrator(world, seed=args.seed, max_actions=args.max_actions)
    history = [world.measure().to_dict()]
    actions = []
    with tqdm(total=args.max_actions, desc="demonstration", unit="action", file=sys.stderr) as bar:
        while (action := demo.step()) is not None:
            actions.append(action.to_dict())
            history.append(world.measure().to_dict())
            bar.update(1)
    ious = [h["iou"] for h in history]
    best = max(range(len(ious)), key=ious.__getitem__)
    summary = {
        "seed": args.seed,
        "actions": len(actions),
        "isc": max(h["coverage"] for h in history),
        "iou": ious[best],
        "success": is_success(ious[best], history[best]["coverage"]),
        "steps": history,
        "episode_actions": actions,
    }
    text = json.dumps(summary, indent=2)
    if args.json:
        path = Path(args.json)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(text)
        tmp.replace(path)
    print(json.dumps({k: summary[k] for k in ("seed", "actions", "isc", "iou", "success")}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="handfold", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("course", help="run the course notebooks headless, in order")
    p.add_argument("--notebooks", default="notebooks", help="folder holding the numbered notebooks")
    p.add_argument("--out", default="outputs", help="folder for the executed notebooks and their files")
    p.set_defaults(func=_course)
    p = sub.add_parser("demonstrate", help="run the scripted demonstrator from a crumpled cloth")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-actions", type=int, default=15)
    p.add_argument("--json", help="write the episode (metrics per step, actions) to this file")
    p.set_defaults(func=_demonstrate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
