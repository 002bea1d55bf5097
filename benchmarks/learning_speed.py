"""How fast an expert learns to walk from scratch: episodes, transitions and wall time
until the 10-episode mean distance of its training episodes reaches a target.

    python benchmarks/learning_speed.py --recipe recipes/experts/default_fast.yaml \
        --seeds 0 1 2 [--set KEY=VALUE ...] [--label NAME] [--out results/learning_speed]

Each seed trains the recipe (`--set` over it, the recipe's own seed replaced) with the
train program's `Trainer`, in this process or on `--workers` processes of the study
runner's pool, and stops at the first episode whose trailing mean of `--window`
episodes (random ones included, counted from the first episode) walks `--target` m, or
after `--max-episodes`. Wall time is the trainer's (episodes and model fits; no
checkpoints). Rows go to `--out`/runs.csv (appended, one per label and seed) and
`--out`/report.md is rewritten from all of them: one line per label, each seed's figures
and the label's recipe changes, so each change of a recipe has its ablation row.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import output_path, outputs_refused

#: The report's folder: the one shipped folder this benchmark writes.
REPORT_FOLDER = "results/learning_speed"

FIELDS = (
    "label",
    "recipe",
    "overrides",
    "seed",
    "reached",
    "episodes",
    "transitions",
    "wall_time_s",
    "final_mean_distance_m",
    "cpu",
)


def learn_until(job: dict[str, Any]) -> dict[str, Any]:
    """Trains one seed until the trailing mean distance reaches the target."""
    from drake_metaloco.programs.train import Trainer, recipe_for

    overrides = [*job["overrides"], f"seed={job['seed']}"]
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "run"
        config, _ = recipe_for(Path(job["recipe"]), overrides, out)
        trainer = Trainer(config, out)
        distances: list[float] = []
        reached = False
        while trainer.next_episode < min(trainer.total_episodes, job["max_episodes"]):
            distances.append(float(trainer.run_episode()["distance_m"]))
            window = distances[-job["window"] :]
            print(
                f"{job['label']} seed {job['seed']} episode {len(distances)}: "
                f"{distances[-1]:.2f} m, trailing mean {np.mean(window):.2f} m",
                file=sys.stderr,
                flush=True,
            )
            if len(window) == job["window"] and np.mean(window) >= job["target"]:
                reached = True
                break
        row = trainer.rows[-1]
    return {
        "label": job["label"],
        "recipe": job["recipe"],
        "overrides": " ".join(job["overrides"]),
        "seed": job["seed"],
        "reached": reached,
        "episodes": len(distances),
        "transitions": int(row["transitions"]),
        "wall_time_s": round(float(row["total_wall_time_s"]), 1),
        "final_mean_distance_m": round(float(np.mean(distances[-job["window"] :])), 3),
        "cpu": job["cpu"],
    }


def row_from_log(log: Path, label: str, target: float, window: int) -> dict[str, Any]:
    """The same figures read off a finished run's `training_log.csv` (e.g. a shipped
    expert's), with its recipe beside it."""
    with log.open() as file:
        rows = list(csv.DictReader(file))
    distances = [float(row["distance_m"]) for row in rows]
    end = len(rows)
    for episode in range(window, len(rows) + 1):
        if np.mean(distances[episode - window : episode]) >= target:
            end = episode
            break
    last = rows[end - 1]
    recipe = log.parent / "recipe.yaml"
    return {
        "label": label,
        "recipe": str(recipe),
        "overrides": f"(its training log, {log})",
        "seed": yaml_seed(recipe),
        "reached": end < len(rows) or np.mean(distances[-window:]) >= target,
        "episodes": end,
        "transitions": int(last["transitions"]),
        "wall_time_s": round(float(last["total_wall_time_s"]), 1),
        "final_mean_distance_m": round(float(np.mean(distances[end - window : end])), 3),
        "cpu": "the training run's machine",
    }


def yaml_seed(recipe: Path) -> int:
    import yaml

    return int(yaml.safe_load(recipe.read_text()).get("seed", 0))


def write_report(rows: list[dict[str, Any]], out: Path, target: float, window: int) -> str:
    lines = [
        f"From scratch until the {window}-episode mean distance of the training episodes "
        f"reaches {target} m (episodes counted from the first, random ones included). "
        f"CPU: {', '.join(sorted({row['cpu'] for row in rows}))}. "
        "Command: `python benchmarks/learning_speed.py`.",
        "",
        "| label | recipe and changes | seeds | reached | episodes per seed | transitions "
        "per seed | wall time per seed (min) | mean episodes | mean transitions | "
        "mean wall time (min) |",
        "| --- | --- | ---: | ---: | --- | --- | --- | ---: | ---: | ---: |",
    ]
    labels: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        labels.setdefault(row["label"], []).append(row)
    for label, group in labels.items():
        group = sorted(group, key=lambda r: int(r["seed"]))
        reached = [str(r["reached"]) == "True" for r in group]
        episodes = [int(r["episodes"]) for r in group]
        transitions = [int(r["transitions"]) for r in group]
        minutes = [float(r["wall_time_s"]) / 60 for r in group]

        def per_seed(values: list, fmt: str = "{}", reached: list[bool] = reached) -> str:
            return " / ".join(
                fmt.format(v) + ("" if ok else " (not reached)")
                for v, ok in zip(values, reached, strict=True)
            )

        changes = group[0]["overrides"] or "as it is"
        lines.append(
            f"| {label} | `{group[0]['recipe']}` {changes} | "
            f"{', '.join(str(r['seed']) for r in group)} | {sum(reached)}/{len(group)} | "
            f"{per_seed(episodes)} | {per_seed(transitions)} | {per_seed(minutes, '{:.1f}')} "
            f"| {np.mean(episodes):.0f} | {np.mean(transitions):.0f} | {np.mean(minutes):.1f} |"
        )
    text = "\n".join(lines) + "\n"
    (out / "report.md").write_text(text)
    return text


def _parser() -> argparse.ArgumentParser:
    parser = ProgramParser(
        prog="python benchmarks/learning_speed.py", description=__doc__.split("\n\n")[0]
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--recipe", type=Path, help="the training recipe")
    source.add_argument(
        "--training-log",
        type=Path,
        help="read a finished run's training_log.csv instead of training (a row of the report)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a recipe field over the recipe's (repeatable)",
    )
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds")
    parser.add_argument("--label", default=None, help="the report's row (default: the recipe)")
    parser.add_argument("--target", type=float, default=3.0, help="m, the mean distance")
    parser.add_argument("--window", type=int, default=10, help="episodes in the mean")
    parser.add_argument("--max-episodes", type=int, default=100, help="give up after these")
    parser.add_argument("--workers", type=int, default=1, help="seeds trained at once")
    parser.add_argument(
        "--out", type=output_path, default=Path(REPORT_FOLDER), help="runs.csv, report.md"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if outputs_refused(parser, args, {"--out": [REPORT_FOLDER]}):
        return 2
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from peers import cpu_name

    from drake_metaloco.blocks.controllers import ControllerError
    from drake_metaloco.learning.settings import RecipeError
    from drake_metaloco.programs.train import recipe_for
    from drake_metaloco.programs.train_recipe import TrainingError
    from drake_metaloco.scenario import ScenarioError
    from drake_metaloco.studies.runner import map_unordered

    if args.training_log is not None:
        if not args.training_log.is_file():
            print(f"--training-log: no such file {args.training_log}", file=sys.stderr)
            return 2
        label = args.label or args.training_log.parent.name
        rows = [row_from_log(args.training_log, label, args.target, args.window)]
        return _record(rows, args)
    if not args.recipe.is_file():
        print(f"--recipe: no such file {args.recipe}", file=sys.stderr)
        return 2
    if args.window < 1 or args.max_episodes < 1 or args.workers < 1:
        print("--window, --max-episodes and --workers must be positive", file=sys.stderr)
        return 2
    try:  # the recipe and its changes are checked before any training
        recipe_for(args.recipe, args.overrides, Path(tempfile.gettempdir()) / "unused")
    except (RecipeError, TrainingError, ScenarioError, ControllerError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    jobs = [
        {
            "label": args.label or args.recipe.stem,
            "recipe": str(args.recipe),
            "overrides": args.overrides,
            "seed": seed,
            "target": args.target,
            "window": args.window,
            "max_episodes": args.max_episodes,
            "cpu": cpu_name(),
        }
        for seed in args.seeds
    ]
    return _record(map_unordered(learn_until, jobs, workers=args.workers), args)


def _record(rows: Iterable[dict[str, Any]], args: argparse.Namespace) -> int:
    """Appends each row to runs.csv as it comes, then rewrites the report from all."""
    args.out.mkdir(parents=True, exist_ok=True)
    runs = args.out / "runs.csv"
    for row in rows:
        new = not runs.is_file()
        with runs.open("a", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=list(FIELDS))
            if new:
                writer.writeheader()
            writer.writerow(row)
        print(
            f"{row['label']} seed {row['seed']}: {row['episodes']} episodes, "
            f"{row['transitions']} transitions, {row['wall_time_s'] / 60:.1f} min"
            + ("" if row["reached"] else " (not reached)"),
            file=sys.stderr,
        )
    with runs.open() as file:
        print(write_report(list(csv.DictReader(file)), args.out, args.target, args.window))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
