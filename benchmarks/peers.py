"""Peers on the same task, by their own libraries: stable-baselines3's SAC and PPO and
mbrl-lib's PETS on the Gymnasium environment (`drake_metaloco/SpotMicro-v0`), at equal
transitions, beside our expert's training.

    pip install -e ".[peers]"
    pip install --no-deps mbrl==0.2.0     # for pets only: see below
    python benchmarks/peers.py [--algorithms sac ppo] [--transitions 20000 100000]
        [--seeds 0 1 2] [--scenario default] [--workers 2] [--out results/peers]
    python benchmarks/peers.py --algorithms pets --transitions 20000 50000

Each (algorithm, seed) is one training run with the library's default hyperparameters
(`--hyperparameters` JSON overrides them, e.g. for a smoke run), evaluated when it has
seen each budget of `--transitions`: the deterministic policy (PETS: its CEM planner on
the ensemble, seeded per episode) for `--eval-episodes` episodes of the scenario (10 s
for `default`, ended by a fall, seeds 10000 on, as the studies'), the distance walked and
the fall rate. So one 100 k run gives the 20 k and the 100 k rows. Runs go in parallel on
the study runner's pool (`--executor local` with `--workers` processes, or `ray`), one
torch thread each.

PETS (benchmarks/peers_pets.py) is mbrl-lib's ensemble and CEM agent with its HalfCheetah
settings, the planner scaled to one CPU thread; its docstring lists them and the install.
mbrl 0.2.0 pins gymnasium 0.26.3 and hydra-core 1.0.3 / omegaconf 2.0, which do not fit
beside gymnasium 1.4.0 on Python 3.11, so it is installed without its pins (an extra cannot
say `--no-deps`); the `[peers]` extra brings the omegaconf 2.3.0 and hydra-core 1.3.2 it
runs on. A PETS step plans 25 000 model rows (0.2-0.4 s on one shared thread) and its
model retrains every 1 000 steps on all the data, so its budgets are 20 k-50 k, not 100 k.

A run checkpoints into `--work-dir` (its model, SAC's and PETS's replay buffers, its rows
so far) at each budget and every `--checkpoint-every` transitions; the same command run
again continues it where it stopped, so the long budgets survive a session's end. The
report covers every run of the scenario in `--work-dir`, so PETS run by its own command
into the same folder appears beside SAC and PPO. `--out` gets:

- peers.csv: one row per (algorithm, budget, seed): library and version,
  hyperparameters, distance, fall rate, training wall time up to that budget;
- report.md: the table, mean and spread over seeds per algorithm and budget;
- peers.png: distance against transitions, with our expert's training (its shipped
  `training_log.csv`: the 10-episode mean distance of its training episodes).
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import output_path, outputs_refused

#: The report's folder: the one shipped folder this benchmark writes.
REPORT_FOLDER = "results/peers"

ALGORITHMS = ("sac", "ppo", "pets")
#: The library each algorithm is by, for the plot's legend and the install hint.
LIBRARIES = {"sac": "SB3", "ppo": "SB3", "pets": "mbrl-lib"}
BENCHMARKS = Path(__file__).resolve().parent
INSTALL = 'pip install -e ".[peers]" (and for pets: pip install --no-deps mbrl==0.2.0)'
#: Evaluation episodes are seeded from here on (the studies' seeds), apart from training.
EVAL_SEED_BASE = 10_000
HYPERPARAMETERS_CELL = 60  # characters; longer ones go under the table
EXPERT_WINDOW = 10  # episodes in the expert's rolling mean (the 10-episode mean)
FIELDS = (
    "algorithm",
    "library",
    "hyperparameters",
    "scenario",
    "transitions",
    "seed",
    "distance_m",
    "distance_std_m",
    "fall_rate",
    "eval_episodes",
    "train_wall_s",
    "cpu",
)


def _make_env(scenario: str, duration_s: float | None = None):
    import gymnasium

    import drake_metaloco.gym  # noqa: F401 (registers the environment)

    if duration_s is not None:
        from drake_metaloco.gym.env import resolve_scenario

        base = resolve_scenario(scenario)
        base.duration_s = duration_s
        return gymnasium.make(drake_metaloco.gym.ENV_ID, scenario=base)
    return gymnasium.make(drake_metaloco.gym.ENV_ID, scenario=scenario)


def evaluate_policy(
    predict: Callable[[np.ndarray, dict], np.ndarray],
    scenario: str,
    episodes: int,
    duration_s: float | None = None,
    start: Callable[[int], None] | None = None,
) -> tuple[list[float], list[bool]]:
    """Distances walked (m) and falls of `predict(observation, info) -> action` over
    `episodes` episodes seeded from `EVAL_SEED_BASE`; `start(seed)`, if given, is called
    as each episode starts (a planner resets and seeds itself there)."""
    env = _make_env(scenario, duration_s)
    distances, falls = [], []
    for episode in range(episodes):
        observation, info = env.reset(seed=EVAL_SEED_BASE + episode)
        if start is not None:
            start(EVAL_SEED_BASE + episode)
        start_x = info["base_position"][0]
        terminated = truncated = False
        while not (terminated or truncated):
            observation, _, terminated, truncated, info = env.step(predict(observation, info))
        distances.append(float(info["base_position"][0] - start_x))
        falls.append(bool(terminated))
    env.close()
    return distances, falls


def cpu_name() -> str:
    """This machine's CPU model (Linux's /proc/cpuinfo), else the platform's word."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def run_name(algorithm: str, seed: int) -> str:
    return f"{algorithm}-seed{seed}"


def pets_module():
    """benchmarks/peers_pets.py (PETS by mbrl-lib), loaded by its path: benchmarks/ is not
    a package, and a Ray worker does not have it on its path."""
    module = sys.modules.get("peers_pets")
    if module is None:
        spec = importlib.util.spec_from_file_location("peers_pets", BENCHMARKS / "peers_pets.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["peers_pets"] = module
        spec.loader.exec_module(module)
    return module


class _Run:
    """One training run's checkpoint folder: the model, its replay buffer (off-policy),
    the training wall time so far, and the rows of the budgets it has reached."""

    def __init__(
        self, folder: Path, model_name: str = "model.zip", buffer_name: str = "replay_buffer.pkl"
    ) -> None:
        self.folder = folder
        self.model_file = folder / model_name
        self.buffer_file = folder / buffer_name
        self.state_file = folder / "state.json"
        self.rows_file = folder / "rows.jsonl"

    def rows(self) -> list[dict[str, Any]]:
        if not self.rows_file.is_file():
            return []
        return [json.loads(line) for line in self.rows_file.read_text().splitlines() if line]

    def train_wall_s(self) -> float:
        if not self.state_file.is_file():
            return 0.0
        return float(json.loads(self.state_file.read_text())["train_wall_s"])

    def timesteps(self) -> int:
        if not self.state_file.is_file():
            return 0
        return int(json.loads(self.state_file.read_text())["timesteps"])

    def hyperparameters(self) -> dict[str, Any]:
        if not self.state_file.is_file():
            return {}
        return json.loads(self.state_file.read_text()).get("hyperparameters", {})

    def check_hyperparameters(self, options: dict[str, Any]) -> None:
        if self.hyperparameters() != options:
            raise ValueError(
                f"{self.folder} was trained with hyperparameters {self.hyperparameters()}, "
                f"not {options}: give another --work-dir"
            )

    def add_row(self, row: dict[str, Any]) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        with self.rows_file.open("a") as file:
            file.write(json.dumps(row) + "\n")

    def save(self, model, train_wall_s: float, hyperparameters: dict[str, Any]) -> None:
        """Model first, then the state that names it: a kill between leaves the last
        complete pair's wall time with a newer model, never a state without its model.
        `model` has `save(path)`, `num_timesteps` and, off-policy, `save_replay_buffer`."""
        self.folder.mkdir(parents=True, exist_ok=True)
        for final, write in (
            (self.model_file, model.save),
            (self.buffer_file, getattr(model, "save_replay_buffer", None)),
        ):
            if write is not None:
                partial = final.with_name(f"{final.stem}.partial{final.suffix}")
                write(partial)
                partial.replace(final)
        state = {
            "train_wall_s": train_wall_s,
            "timesteps": int(model.num_timesteps),
            "hyperparameters": hyperparameters,
        }
        partial_state = self.folder / "state.partial.json"
        partial_state.write_text(json.dumps(state))
        partial_state.replace(self.state_file)


class _Budgets:
    """When a run evaluates and checkpoints: at each budget it passes (one row each, by
    `evaluate(budget, train_wall_s)`) and every `checkpoint_every` transitions (by
    `save(train_wall_s)`). The time these take is not counted as training."""

    def __init__(
        self,
        run: _Run,
        budgets: list[int],
        *,
        checkpoint_every: int,
        steps: int,
        evaluate: Callable[[int, float], dict[str, Any]],
        save: Callable[[float], None],
    ) -> None:
        self.run, self.budgets, self.checkpoint_every = run, budgets, checkpoint_every
        self.evaluate, self.save = evaluate, save
        self.done = {row["transitions"] for row in run.rows()}
        self.wall_before = run.train_wall_s()
        self.start = time.perf_counter()
        self.excluded_s = 0.0
        self.last_checkpoint = steps

    def train_wall_s(self) -> float:
        return self.wall_before + time.perf_counter() - self.start - self.excluded_s

    def on_step(self, steps: int) -> None:
        due = [b for b in self.budgets if b not in self.done and steps >= b]
        every = self.checkpoint_every
        if due or (every and steps - self.last_checkpoint >= every):
            paused = time.perf_counter()
            wall = self.train_wall_s()
            for budget in due:
                self.run.add_row(self.evaluate(budget, wall))
                self.done.add(budget)
            self.save(wall)
            self.last_checkpoint = steps
            self.excluded_s += time.perf_counter() - paused


def _row(
    job: dict[str, Any],
    library: str,
    hyperparameters: str,
    budget: int,
    wall: float,
    distances: list[float],
    falls: list[bool],
) -> dict[str, Any]:
    return {
        "algorithm": job["algorithm"],
        "library": library,
        "hyperparameters": hyperparameters,
        "scenario": job["scenario"],
        "transitions": budget,
        "seed": job["seed"],
        "distance_m": float(np.mean(distances)),
        "distance_std_m": float(np.std(distances)),
        "fall_rate": float(np.mean(falls)),
        "eval_episodes": len(distances),
        "train_wall_s": round(wall, 1),
        "cpu": cpu_name(),
    }


def train_and_evaluate(job: dict[str, Any]) -> list[dict[str, Any]]:
    """One run of `job["algorithm"]`, evaluated at each of `job["budgets"]`; continues
    from its checkpoint in `job["work_dir"]` if there is one. Returns its rows."""
    import torch

    torch.set_num_threads(1)
    budgets = sorted(job["budgets"])
    folder = Path(job["work_dir"]) / run_name(job["algorithm"], job["seed"])
    if all(budget in {row["transitions"] for row in _Run(folder).rows()} for budget in budgets):
        rows = _Run(folder).rows()
    elif job["algorithm"] == "pets":
        rows = _train_pets(job, folder, budgets)
    else:
        rows = _train_stable_baselines(job, folder, budgets)
    return [row for row in rows if row["transitions"] in budgets]


def _train_stable_baselines(
    job: dict[str, Any], folder: Path, budgets: list[int]
) -> list[dict[str, Any]]:
    import stable_baselines3
    from stable_baselines3.common.callbacks import BaseCallback

    algorithm, seed, scenario = job["algorithm"], job["seed"], job["scenario"]
    options = dict(job.get("hyperparameters") or {})
    run = _Run(folder)
    classes = {"sac": stable_baselines3.SAC, "ppo": stable_baselines3.PPO}
    env = _make_env(scenario)
    if run.model_file.is_file():
        run.check_hyperparameters(options)
        model = classes[algorithm].load(run.model_file, env=env, device="cpu")
        if run.buffer_file.is_file() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(run.buffer_file)
    else:
        model = classes[algorithm]("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **options)

    def evaluate(budget: int, wall: float) -> dict[str, Any]:
        def predict(observation: np.ndarray, info: dict) -> np.ndarray:
            return model.predict(observation, deterministic=True)[0]

        distances, falls = evaluate_policy(
            predict, scenario, job["eval_episodes"], job.get("eval_duration_s")
        )
        library = f"stable-baselines3 {stable_baselines3.__version__}"
        text = json.dumps(options, sort_keys=True) if options else "defaults"
        return _row(job, library, text, budget, wall, distances, falls)

    schedule = _Budgets(
        run,
        budgets,
        checkpoint_every=int(job.get("checkpoint_every") or 0),
        steps=model.num_timesteps,
        evaluate=evaluate,
        save=lambda wall: run.save(model, wall, options),
    )

    class BudgetEvaluation(BaseCallback):
        def _on_step(self) -> bool:
            schedule.on_step(self.num_timesteps)
            return True

    model.learn(
        total_timesteps=max(budgets) - model.num_timesteps,
        callback=BudgetEvaluation(),
        reset_num_timesteps=False,
    )
    env.close()
    return run.rows()


def _train_pets(job: dict[str, Any], folder: Path, budgets: list[int]) -> list[dict[str, Any]]:
    pets = pets_module()
    options = dict(job.get("hyperparameters") or {})
    chosen = pets.settings(options)
    run = _Run(folder, pets.Pets.MODEL_FILE, pets.Pets.BUFFER_FILE)
    env = _make_env(job["scenario"])
    # The buffer holds the run so far even where this command's budgets are smaller.
    capacity = max(*budgets, run.timesteps())
    model = pets.Pets(env, seed=job["seed"], hyperparameters=chosen, capacity=capacity)
    if run.model_file.is_file():
        run.check_hyperparameters(options)
        model.load(run.model_file, run.buffer_file)
    library = pets.library_version()
    text = json.dumps(chosen, sort_keys=True)

    def evaluate(budget: int, wall: float) -> dict[str, Any]:
        with model.evaluation_policy() as (predict, start):
            distances, falls = evaluate_policy(
                predict, job["scenario"], job["eval_episodes"], job.get("eval_duration_s"), start
            )
        return _row(job, library, text, budget, wall, distances, falls)

    schedule = _Budgets(
        run,
        budgets,
        checkpoint_every=int(job.get("checkpoint_every") or 0),
        steps=model.num_timesteps,
        evaluate=evaluate,
        save=lambda wall: run.save(model, wall, options),
    )
    model.learn(max(budgets) - model.num_timesteps, schedule.on_step)
    env.close()
    return run.rows()


def expert_curve(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Our expert's training: cumulative transitions and the rolling mean distance."""
    with path.open() as file:
        rows = list(csv.DictReader(file))
    transitions = np.array([float(row["transitions"]) for row in rows])
    distances = np.array([float(row["distance_m"]) for row in rows])
    window = np.ones(EXPERT_WINDOW) / EXPERT_WINDOW
    rolling = np.convolve(distances, window, mode="valid")
    return transitions[EXPERT_WINDOW - 1 :], rolling


def expert_at(path: Path, transitions: int) -> float | None:
    """Our expert's 10-episode mean distance when it had seen `transitions`, or None."""
    seen, rolling = expert_curve(path)
    reached = np.nonzero(seen <= transitions)[0]
    return float(rolling[reached[-1]]) if len(reached) else None


def write_results(rows: list[dict[str, Any]], out: Path, expert_log: Path | None) -> None:
    """peers.csv, report.md (the table) and peers.png (distance against transitions)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    rows = sorted(rows, key=lambda r: (r["algorithm"], r["transitions"], r["seed"]))
    with (out / "peers.csv").open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(FIELDS), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    groups: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["algorithm"], row["transitions"]), []).append(row)
    has_expert = expert_log is not None and expert_log.is_file()
    lines = [
        f"Scenario `{rows[0]['scenario']}`; each run evaluated over {rows[0]['eval_episodes']} "
        f"episodes (seeds {EVAL_SEED_BASE}-{EVAL_SEED_BASE + rows[0]['eval_episodes'] - 1}) "
        f"with its deterministic policy (PETS: its planner, seeded per episode); mean ± "
        f"spread over the seeds. CPU: {rows[0]['cpu']}.",
        "",
        "| algorithm | library | hyperparameters | transitions | seeds | distance in the "
        "episode (m) | fall rate | train wall time (s) |"
        + (" our expert at these transitions (m) |" if has_expert else ""),
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"
        + (" ---: |" if has_expert else ""),
    ]
    notes: list[str] = []  # hyperparameters too long for a cell, listed under the table
    figure, axes = plt.subplots(figsize=(6, 4))
    for (algorithm, transitions), group in sorted(groups.items()):
        hyperparameters = group[0]["hyperparameters"]
        if len(hyperparameters) > HYPERPARAMETERS_CELL:
            if hyperparameters not in notes:
                notes.append(hyperparameters)
            hyperparameters = f"note {notes.index(hyperparameters) + 1}"
        distances = [row["distance_m"] for row in group]
        spread = f" ± {statistics.stdev(distances):.2f}" if len(distances) > 1 else ""
        line = (
            f"| {algorithm.upper()} | {group[0]['library']} | {hyperparameters} "
            f"| {transitions} | {len(group)} | {np.mean(distances):.2f}{spread} "
            f"| {np.mean([row['fall_rate'] for row in group]):.2f} "
            f"| {np.mean([row['train_wall_s'] for row in group]):.0f} |"
        )
        if has_expert:
            expert = expert_at(expert_log, transitions)
            trained_to = int(expert_curve(expert_log)[0][-1])
            if expert is None:
                line += " (before its first 10) |"
            elif transitions > trained_to:  # its training ended before this budget
                line += f" {expert:.2f} (its last, at {trained_to}) |"
            else:
                line += f" {expert:.2f} |"
        lines.append(line)
    lines.extend(f"\nNote {number}: `{text}`" for number, text in enumerate(notes, 1))
    for algorithm in sorted({row["algorithm"] for row in rows}):
        points = sorted(
            (t, np.mean([r["distance_m"] for r in g]))
            for (a, t), g in groups.items()
            if a == algorithm
        )
        axes.plot(
            *zip(*points, strict=True), "o-", label=f"{LIBRARIES[algorithm]} {algorithm.upper()}"
        )
    if has_expert:
        transitions, rolling = expert_curve(expert_log)
        axes.plot(transitions, rolling, "-", label=f"our expert ({EXPERT_WINDOW}-episode mean)")
        lines.append(
            f"\nOur expert: `{expert_log.parent.name}`'s training log (the distance of its "
            f"training episodes, {EXPERT_WINDOW}-episode mean, at the transitions it had seen)."
        )
    axes.set_xscale("log")
    axes.set_xlabel("environment transitions")
    axes.set_ylabel("distance in the episode (m)")
    axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2)  # clear of every point
    figure.tight_layout()
    figure.savefig(out / "peers.png", dpi=120)
    plt.close(figure)
    (out / "report.md").write_text("\n".join(lines) + "\n")


def _parser() -> argparse.ArgumentParser:
    parser = ProgramParser(prog="python benchmarks/peers.py", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--algorithms",
        nargs="+",
        choices=ALGORITHMS,
        default=["sac", "ppo"],
        help="the peers to train (pets also needs: pip install --no-deps mbrl==0.2.0)",
    )
    parser.add_argument(
        "--transitions",
        nargs="+",
        type=int,
        default=[20_000, 100_000],
        help="the budgets each run is evaluated at (it trains to the largest)",
    )
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="one run per seed")
    parser.add_argument("--scenario", default="default", help="the scenario to learn")
    parser.add_argument(
        "--eval-episodes", type=int, default=10, help="evaluation episodes per budget"
    )
    parser.add_argument(
        "--eval-duration",
        type=float,
        default=None,
        help="s of an evaluation episode; default the scenario's",
    )
    parser.add_argument(
        "--hyperparameters",
        type=json.loads,
        default={},
        help="JSON per algorithm over its defaults (SB3's; pets: peers_pets.DEFAULTS), "
        'e.g. \'{"ppo": {"n_steps": 64}, "pets": {"planning_horizon": 5}}\'',
    )
    parser.add_argument("--workers", type=int, default=1, help="runs at once")
    parser.add_argument(
        "--executor", default="local", help="the study runner's executor: local or ray"
    )
    parser.add_argument("--ray-address", default=None, help="a Ray cluster (with ray)")
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=25_000,
        help="transitions between checkpoints (besides each budget)",
    )
    parser.add_argument(
        "--work-dir",
        type=output_path,
        default=Path("runs/peers"),
        help="the runs' checkpoints; the same command continues from them",
    )
    parser.add_argument("--out", type=output_path, default=Path(REPORT_FOLDER), help="the report")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="train nothing: write the report of the runs already in --work-dir",
    )
    parser.add_argument(
        "--expert-log",
        type=Path,
        default=None,
        help="our expert's training_log.csv (default: the shipped expert:default's)",
    )
    return parser


def _arguments(argv: list[str] | None) -> argparse.Namespace | None:
    """The command line; None where an output or the scenario is refused (one line said)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if outputs_refused(parser, args, {"--out": [REPORT_FOLDER]}):
        return None
    from drake_metaloco.scenario import scenario_names

    if args.scenario not in scenario_names():
        valid = ", ".join(scenario_names())
        print(f"error: unknown scenario {args.scenario!r}; valid: {valid}", file=sys.stderr)
        return None
    return args


def main(argv: list[str] | None = None) -> int:
    args = _arguments(argv)
    if args is None:
        return 2
    needs = {"stable_baselines3": {"sac", "ppo"}, "mbrl": {"pets"}}
    for module, algorithms in needs.items():
        if algorithms & set(args.algorithms) and importlib.util.find_spec(module) is None:
            print(
                f"{sorted(algorithms & set(args.algorithms))} need {module}: {INSTALL}",
                file=sys.stderr,
            )
            return 2
    from drake_metaloco.studies.runner import EXECUTORS, map_unordered

    if min(args.transitions) < 1 or args.eval_episodes < 1 or args.workers < 1:
        print("--transitions, --eval-episodes and --workers must be positive", file=sys.stderr)
        return 2
    if args.executor not in EXECUTORS:
        print(
            f"--executor: unknown {args.executor!r}; valid: {', '.join(EXECUTORS)}", file=sys.stderr
        )
        return 2
    unknown = set(args.hyperparameters) - set(ALGORITHMS)
    if unknown:
        print(f"--hyperparameters: unknown algorithms {sorted(unknown)}", file=sys.stderr)
        return 2
    if "pets" in args.algorithms:
        try:
            chosen = pets_module().settings(args.hyperparameters.get("pets"))
        except ValueError as error:
            print(f"--hyperparameters: {error}", file=sys.stderr)
            return 2
        # PETS evaluates its planner on the model, which is first trained after exploring.
        if min(args.transitions) <= chosen["initial_exploration_steps"]:
            print(
                f"--transitions: pets explores at random for its first "
                f"{chosen['initial_exploration_steps']} (initial_exploration_steps); "
                "each budget must be larger",
                file=sys.stderr,
            )
            return 2
    jobs = [
        {
            "algorithm": algorithm,
            "budgets": sorted(set(args.transitions)),
            "seed": seed,
            "scenario": args.scenario,
            "eval_episodes": args.eval_episodes,
            "eval_duration_s": args.eval_duration,
            "hyperparameters": args.hyperparameters.get(algorithm),
            "checkpoint_every": args.checkpoint_every,
            "work_dir": str(args.work_dir),
        }
        for algorithm in args.algorithms
        for seed in args.seeds
    ]
    rows = []
    results = map_unordered(
        train_and_evaluate,
        [] if args.report_only else jobs,
        workers=args.workers,
        executor=args.executor,
        ray_address=args.ray_address,
    )
    for run_rows in results:
        print(f"done: {run_rows[0]['algorithm']} seed {run_rows[0]['seed']}", file=sys.stderr)
    # The report covers every run of the scenario in the work folder, e.g. a seed that an
    # earlier command took on to a larger budget.
    for rows_file in sorted(args.work_dir.glob("*/rows.jsonl")):
        rows.extend(
            row for row in _Run(rows_file.parent).rows() if row["scenario"] == args.scenario
        )
    expert_log = args.expert_log
    if expert_log is None:
        from drake_metaloco.blocks.controllers.registry import learned_root

        expert_log = learned_root("experts") / "default" / "training_log.csv"
    write_results(rows, args.out, expert_log)
    print((args.out / "report.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
