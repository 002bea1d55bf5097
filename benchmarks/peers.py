"""Model-free peers on the same task: stable-baselines3's SAC and PPO on the Gymnasium
environment (`drake_metaloco/SpotMicro-v0`), at equal transitions, beside our expert.

    pip install -e ".[peers]"
    python benchmarks/peers.py [--algorithms sac ppo] [--transitions 20000 100000]
        [--seeds 0 1 2] [--scenario default] [--out results/peers]

Each (algorithm, budget, seed) trains the library's own algorithm with its default
hyperparameters (`--hyperparameters` JSON overrides them, e.g. for a smoke run) for
that many environment transitions, then runs the deterministic policy for
`--eval-episodes` episodes of the scenario (10 s for `default`, ended by a fall) and
reports the distance walked and the fall rate. Runs go in parallel over `--workers`
processes (one torch thread each). `--out` gets:

- peers.csv: one row per run (library and version, hyperparameters, wall time);
- peers.md: the table, mean and spread over seeds per algorithm and budget;
- peers.png: distance against transitions, with our expert's training (its shipped
  `training_log.csv`: the 10-episode mean distance of its training episodes).

Budget: on this 2-core machine an env step is ~3.5 ms and an SB3 SAC update several
more, so 20 k transitions take minutes per run, 100 k about an hour and 500 k many
hours: run the large budgets in the background, not in a test.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ALGORITHMS = ("sac", "ppo")
#: Evaluation episodes are seeded from here on, apart from any training seed.
EVAL_SEED_BASE = 10_000
EXPERT_WINDOW = 10  # episodes in the expert's rolling mean (the 10-episode mean)


def _make_env(scenario: str, duration_s: float | None = None):
    import gymnasium

    import drake_metaloco.gym  # noqa: F401 (registers the environment)

    if duration_s is not None:
        from drake_metaloco.gym.env import resolve_scenario

        base = resolve_scenario(scenario)
        base.duration_s = duration_s
        return gymnasium.make(drake_metaloco.gym.ENV_ID, scenario=base)
    return gymnasium.make(drake_metaloco.gym.ENV_ID, scenario=scenario)


def train_and_evaluate(
    algorithm: str,
    transitions: int,
    seed: int,
    *,
    scenario: str = "default",
    eval_episodes: int = 3,
    eval_duration_s: float | None = None,
    hyperparameters: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One run: SB3's `algorithm` trained for `transitions` steps, then evaluated."""
    import stable_baselines3
    import torch

    torch.set_num_threads(1)
    classes = {"sac": stable_baselines3.SAC, "ppo": stable_baselines3.PPO}
    options = dict(hyperparameters or {})
    env = _make_env(scenario)
    model = classes[algorithm]("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **options)
    start = time.perf_counter()
    model.learn(total_timesteps=transitions)
    train_wall_s = time.perf_counter() - start
    distances, falls = [], []
    eval_env = _make_env(scenario, eval_duration_s)
    for episode in range(eval_episodes):
        observation, info = eval_env.reset(seed=EVAL_SEED_BASE + episode)
        start_x = info["base_position"][0]
        terminated = truncated = False
        while not (terminated or truncated):
            action, _ = model.predict(observation, deterministic=True)
            observation, _, terminated, truncated, info = eval_env.step(action)
        distances.append(float(info["base_position"][0] - start_x))
        falls.append(bool(terminated))
    return {
        "algorithm": algorithm,
        "library": f"stable-baselines3 {stable_baselines3.__version__}",
        "hyperparameters": json.dumps(options, sort_keys=True) if options else "defaults",
        "scenario": scenario,
        "transitions": transitions,
        "seed": seed,
        "timesteps_done": int(model.num_timesteps),
        "distance_m": float(np.mean(distances)),
        "fall_rate": float(np.mean(falls)),
        "eval_episodes": eval_episodes,
        "train_wall_s": train_wall_s,
    }


def _run(job: dict[str, Any]) -> dict[str, Any]:
    return train_and_evaluate(**job)


def expert_curve(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Our expert's training: cumulative transitions and the rolling mean distance."""
    with path.open() as file:
        rows = list(csv.DictReader(file))
    transitions = np.array([float(row["transitions"]) for row in rows])
    distances = np.array([float(row["distance_m"]) for row in rows])
    window = np.ones(EXPERT_WINDOW) / EXPERT_WINDOW
    rolling = np.convolve(distances, window, mode="valid")
    return transitions[EXPERT_WINDOW - 1 :], rolling


def write_results(rows: list[dict[str, Any]], out: Path, expert_log: Path | None) -> None:
    """peers.csv, peers.md (the table) and peers.png (distance against transitions)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    with (out / "peers.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    groups: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["algorithm"], row["transitions"]), []).append(row)
    lines = [
        "| algorithm | library | hyperparameters | transitions | seeds | distance in the "
        "episode (m) | fall rate | train wall time (s) |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    figure, axes = plt.subplots(figsize=(6, 4))
    for (algorithm, transitions), group in sorted(groups.items()):
        distances = [row["distance_m"] for row in group]
        spread = statistics.stdev(distances) if len(distances) > 1 else 0.0
        lines.append(
            f"| {algorithm.upper()} | {group[0]['library']} | {group[0]['hyperparameters']} "
            f"| {transitions} | {len(group)} | {np.mean(distances):.2f} ± {spread:.2f} "
            f"| {np.mean([row['fall_rate'] for row in group]):.2f} "
            f"| {np.mean([row['train_wall_s'] for row in group]):.0f} |"
        )
    for algorithm in sorted({row["algorithm"] for row in rows}):
        points = sorted(
            (t, np.mean([r["distance_m"] for r in g]))
            for (a, t), g in groups.items()
            if a == algorithm
        )
        axes.plot(*zip(*points, strict=True), "o-", label=f"SB3 {algorithm.upper()}")
    if expert_log is not None and expert_log.is_file():
        transitions, rolling = expert_curve(expert_log)
        axes.plot(transitions, rolling, "-", label=f"our expert ({EXPERT_WINDOW}-episode mean)")
        lines.append(
            f"\nOur expert: {expert_log} (distance of its training episodes, "
            f"{EXPERT_WINDOW}-episode mean)."
        )
    axes.set_xscale("log")
    axes.set_xlabel("environment transitions")
    axes.set_ylabel("distance in the episode (m)")
    axes.legend()
    figure.tight_layout()
    figure.savefig(out / "peers.png", dpi=120)
    plt.close(figure)
    (out / "peers.md").write_text("\n".join(lines) + "\n")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=list(ALGORITHMS))
    parser.add_argument("--transitions", nargs="+", type=int, default=[20_000, 100_000])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--scenario", default="default")
    parser.add_argument("--eval-episodes", type=int, default=3)
    parser.add_argument(
        "--eval-duration", type=float, default=None, help="s; default the scenario's"
    )
    parser.add_argument(
        "--hyperparameters",
        type=json.loads,
        default={},
        help='JSON per algorithm over SB3\'s defaults, e.g. \'{"ppo": {"n_steps": 64}}\'',
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("results/peers"))
    parser.add_argument(
        "--expert-log",
        type=Path,
        default=None,
        help="our expert's training_log.csv (default: the shipped expert:default's)",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print('needs stable-baselines3: pip install -e ".[peers]"', file=sys.stderr)
        return 2
    if min(args.transitions) < 1 or args.eval_episodes < 1 or args.workers < 1:
        print("--transitions, --eval-episodes and --workers must be positive", file=sys.stderr)
        return 2
    unknown = set(args.hyperparameters) - set(ALGORITHMS)
    if unknown:
        print(f"--hyperparameters: unknown algorithms {sorted(unknown)}", file=sys.stderr)
        return 2
    jobs = [
        {
            "algorithm": algorithm,
            "transitions": transitions,
            "seed": seed,
            "scenario": args.scenario,
            "eval_episodes": args.eval_episodes,
            "eval_duration_s": args.eval_duration,
            "hyperparameters": args.hyperparameters.get(algorithm),
        }
        for algorithm in args.algorithms
        for transitions in args.transitions
        for seed in args.seeds
    ]
    if args.workers == 1:
        rows = [_run(job) for job in jobs]
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            rows = list(pool.map(_run, jobs))
    expert_log = args.expert_log
    if expert_log is None:
        from drake_metaloco.blocks.controllers.registry import learned_root

        expert_log = learned_root("experts") / "default" / "training_log.csv"
    write_results(rows, args.out, expert_log)
    print((args.out / "peers.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
