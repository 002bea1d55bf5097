"""Trains an expert for one condition with model-based RL (the paper's Algorithm 1).

    python -m drake_metaloco.train --recipe recipes/experts/default.yaml --out runs/default
    python -m drake_metaloco.train --out runs/tiny --set condition=slippery --set episodes=5

The recipe (a `TrainingConfig` as YAML, `--set KEY=VALUE` over it) says everything:
first `random_episodes` episodes with the `random` controller; then, for each episode,
the forward model is retrained on all data and a 10 s MPC episode in the scenario's
diagram adds its transitions. After every episode the run is checkpointed (model,
optimiser, dataset, random state, log); run the same command again and it continues
where it stopped (`--set episodes=N` extends a finished run; any other change is
refused), also after a checkpoint that could not be written (a full disk: one line, exit
2). The output directory is an expert: `model.pt` + `expert.json` + the resolved
`recipe.yaml`, usable as `--controller expert:DIR`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from drake_metaloco.blocks.controllers import ControllerError, set_torch_threads
from drake_metaloco.blocks.controllers.mpc import (
    EXPERT_CONFIG_FILE,
    EXPERT_MODEL_FILE,
    MpcController,
    resolve_expert,
)
from drake_metaloco.blocks.controllers.registry import model_robot, read_model_settings
from drake_metaloco.blocks.controllers.simple import RandomController
from drake_metaloco.blocks.observation import observation_names
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner, episode_metrics
from drake_metaloco.learning.dataset import TransitionDataset
from drake_metaloco.learning.models.file_format import safe_torch_load
from drake_metaloco.learning.models.forward_model import (
    ForwardModel,
    ForwardModelConfig,
    fit_forward_model,
)
from drake_metaloco.programs.artifacts import (
    OutputError,
    atomic_torch_save,
    atomic_write_csv,
    atomic_write_file,
    atomic_write_text,
    check_output_folder,
    deferred_interrupts,
    git_commit,
    interrupted,
    output_lock,
    refuse_finished,
)
from drake_metaloco.programs.output_paths import EXPERTS, check_outputs
from drake_metaloco.programs.recipes import (
    RECIPE_FILE,
    RecipeError,
    recipe_parser,
    recipe_text,
)
from drake_metaloco.programs.train_recipe import (  # noqa: F401 (recipe_for: its users')
    CHECKPOINT_FILE,
    CONFIG_FILE,
    CheckpointWriteError,
    TrainingConfig,
    TrainingError,
    recipe_for,
)
from drake_metaloco.programs.training_log import (  # noqa: F401 (LOG_FILE: its users')
    CURVE_FILE,
    LOG_COLUMNS,
    LOG_FILE,
    episode_reward,
    plot_learning_curve,
)
from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import ScenarioError, load_scenario

DATASET_FILE = "dataset.npz"


class Trainer:
    """Algorithm 1, one episode at a time, checkpointed after each."""

    def __init__(self, config: TrainingConfig, out: Path) -> None:
        self.config = config
        self.out = out
        scenario = load_scenario(config.condition)
        self.robot = robot = robot_description(scenario.robot)
        state_dim, action_dim = len(observation_names(robot)), robot.num_joints
        random_controller = RandomController(
            action_half_range=config.mpc.action_half_range,
            nominal_joint_positions=config.mpc.nominal_joint_positions,
            robot=robot,
        )
        self._random_runner = EpisodeRunner(MakeScenarioDiagram(scenario, random_controller))
        with torch.random.fork_rng():  # seeded initial weights, global RNG untouched
            torch.manual_seed(config.seed)
            self.model = ForwardModel(
                ForwardModelConfig(state_dim=state_dim, action_dim=action_dim)
            )
        self._mpc = MpcController(self.model, config.mpc, robot=robot)
        self._mpc_runner = EpisodeRunner(MakeScenarioDiagram(scenario, self._mpc))
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.learning_rate)
        self.dataset = TransitionDataset(
            state_dim, action_dim, heldout_fraction=config.heldout_fraction
        )
        if config.init_from is not None:
            self._start_from_expert(config.init_from, with_data=config.init_data)
        self.generator = torch.Generator().manual_seed(config.seed)
        self.rows: list[dict[str, Any]] = []
        self.elapsed_s = 0.0
        self.git_commits = [git_commit()]  # the code each (resumed) part ran

    def _start_from_expert(self, spec: str, *, with_data: bool) -> None:
        try:
            directory = resolve_expert(spec)
        except FileNotFoundError:
            raise TrainingError(f"--init-from: no expert {spec!r}") from None
        try:
            # Both robots' models have the same sizes: only expert.json tells them apart.
            config_path = directory / EXPERT_CONFIG_FILE
            model_robot(read_model_settings(config_path, ()), config_path, self.robot)
        except ValueError as error:
            raise TrainingError(f"--init-from {spec}: {error}") from None
        try:
            source = ForwardModel.load(directory / EXPERT_MODEL_FILE)
            self.model.load_state_dict(source.state_dict())
        except (RuntimeError, ValueError) as error:
            raise TrainingError(f"--init-from {spec}: {error}") from None
        if with_data:
            if not (directory / DATASET_FILE).is_file():
                raise TrainingError(f"--init-data: expert {spec!r} ships no {DATASET_FILE}")
            self.dataset = _load_dataset(directory / DATASET_FILE, f"--set init_from={spec}")

    @property
    def next_episode(self) -> int:
        return len(self.rows)

    @property
    def total_episodes(self) -> int:
        return self.config.random_episodes + self.config.episodes

    def run_episode(self) -> dict[str, Any]:
        start = time.perf_counter()
        episode = self.next_episode
        seed = self.config.seed * 100_000 + episode
        losses = {"train_loss": np.nan, "heldout_loss": np.nan}
        train_time = 0.0
        if episode < self.config.random_episodes:
            runner, controller = self._random_runner, "random"
        else:
            runner, controller = self._mpc_runner, "mpc"
            train_start = time.perf_counter()
            # Statistics of all data so far; the weights are retrained right after. A
            # fine-tuned model keeps the statistics its starting weights were trained under.
            if self.config.init_from is None:
                self.model.set_normalization(self.dataset, overwrite=True)
            losses = fit_forward_model(
                self.model,
                self.dataset,
                epochs=self.config.epochs_per_episode,
                batch_size=self.config.batch_size,
                generator=self.generator,
                optimizer=self.optimizer,
            )
            train_time = time.perf_counter() - train_start
        log = runner.run(duration_s=self.config.episode_duration_s, seed=seed)
        if len(log.actions):
            self.dataset.add_episode(log.observations, log.actions)
        metrics = episode_metrics(log)
        self.elapsed_s += time.perf_counter() - start
        row = {
            "episode": episode,
            "controller": controller,
            "seed": seed,
            "duration_s": metrics["duration_s"],
            "distance_m": metrics["distance_m"],
            "fell": metrics["fell"],
            "fell_at_s": metrics["fell_at_s"],
            "reward": episode_reward(log, self.config.mpc, self.robot),
            "train_loss": losses["train_loss"],
            "heldout_loss": losses["heldout_loss"],
            "transitions": len(self.dataset),
            "mpc_step_ms_median": metrics.get("mpc_step_ms_median"),
            "train_time_s": train_time,
            "episode_wall_time_s": time.perf_counter() - start,
            "total_wall_time_s": self.elapsed_s,
        }
        self.rows.append(row)
        return row

    # Checkpoints -------------------------------------------------------------------

    def save_checkpoint(self) -> None:
        """Everything needed to continue exactly: written to temporary files, then renamed.

        The commit is the checkpoint's rename: it names how many of the dataset's episodes
        are committed, so a run killed after the dataset's rename and before the
        checkpoint's resumes from the checkpoint, the dataset cut back to it (episodes
        are only ever appended). The log, model and expert.json are derived from the
        checkpoint and rewritten at the next one.
        """
        atomic_write_file(self.out / DATASET_FILE, self.dataset.save)
        checkpoint = {
            "format": "drake_metaloco.training_checkpoint",
            "version": 1,
            "config": self.config.to_dict(),
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "rows": self.rows,
            "elapsed_s": self.elapsed_s,
            "git_commits": self.git_commits,
            "dataset_episodes": self.dataset.num_episodes,
        }
        atomic_torch_save(checkpoint, self.out / CHECKPOINT_FILE)
        self._write_log()
        self._write_expert()

    def load_checkpoint(self) -> None:
        path = self.out / CHECKPOINT_FILE
        try:  # tensors and plain values only: nothing in the file runs
            checkpoint = safe_torch_load(path, "training checkpoint")
        except ValueError as error:
            raise TrainingError(f"cannot read checkpoint {error}") from None
        if not isinstance(checkpoint, dict) or checkpoint.get("format") != (
            "drake_metaloco.training_checkpoint"
        ):
            raise TrainingError(f"{path} is not a drake_metaloco training checkpoint")
        # Only the number of MPC episodes may change on resume: a run can be extended.
        # Settings added since the checkpoint was written take their defaults, as it ran.
        try:
            saved = TrainingConfig.from_dict(checkpoint["config"]).to_dict()
        except (TypeError, ValueError) as error:
            raise TrainingError(f"{path} holds an unreadable configuration: {error}") from None
        saved["episodes"] = self.config.episodes
        if saved != self.config.to_dict():
            raise TrainingError(
                f"{path} was made with another configuration; resume with the same "
                f"arguments or a new --out (saved: {checkpoint['config']})"
            )
        done = len(checkpoint.get("rows", []))
        if done > self.total_episodes:
            # A run only grows: fewer episodes would rewrite its recipe below its log.
            raise TrainingError(
                f"{self.out} holds {done} finished episodes; episodes="
                f"{self.config.episodes} ({self.total_episodes} with the random ones) would "
                f"cut it: a run only grows (episodes={done - self.config.random_episodes} or "
                "more, or a new --out)"
            )
        try:
            self.model.load_state_dict(checkpoint["model"])
            self.optimizer.load_state_dict(checkpoint["optimizer"])
            self.generator.set_state(checkpoint["generator"])
        except (RuntimeError, ValueError, KeyError) as error:
            raise TrainingError(
                f"checkpoint in {self.out} does not fit this model: {error}"
            ) from None
        self.dataset = _load_dataset(self.out / DATASET_FILE, f"cannot resume {self.out}")
        committed = int(checkpoint["dataset_episodes"])
        if self.dataset.num_episodes < committed:
            raise TrainingError(f"{self.out / DATASET_FILE} does not match {path}")
        # More: killed between the dataset's rename and the checkpoint's; that episode
        # is run again.
        self.dataset.keep_first_episodes(committed)
        self.rows = list(checkpoint["rows"])
        self.elapsed_s = float(checkpoint["elapsed_s"])
        self.git_commits = [*checkpoint.get("git_commits", []), git_commit()]

    def _write_log(self) -> None:
        atomic_write_csv(self.out / LOG_FILE, self.rows, LOG_COLUMNS)

    def _write_expert(self) -> None:
        metadata = {
            "condition": self.config.condition,
            "episodes_done": self.next_episode,
            "transitions": len(self.dataset),
        }
        atomic_write_file(
            self.out / EXPERT_MODEL_FILE, lambda path: self.model.save(path, metadata=metadata)
        )
        mpc_rows = [row for row in self.rows if row["controller"] == "mpc"]
        expert = {
            "robot": self.robot.name,
            "mpc": self.config.mpc.to_dict(),
            "training": {
                "command": f"python -m drake_metaloco.train --recipe {self.out / RECIPE_FILE} "
                f"--out {self.out}",
                "config": self.config.to_dict(),
                "git_commit": self.git_commits[0],
                "git_commits_of_resumed_parts": self.git_commits[1:],
                "episodes_done": self.next_episode,
                "mpc_episodes_done": len(mpc_rows),
                "wall_time_s": round(self.elapsed_s, 1),
                "transitions": len(self.dataset),
                "last_10_mpc_distance_m": _mean([r["distance_m"] for r in mpc_rows[-10:]]),
                "last_10_mpc_falls": sum(bool(r["fell"]) for r in mpc_rows[-10:]),
            },
        }
        atomic_write_text(self.out / EXPERT_CONFIG_FILE, json.dumps(expert, indent=2) + "\n")

    def plot_learning_curve(self) -> None:
        plot_learning_curve(self.rows, self.config.condition, self.out / CURVE_FILE)


def _load_dataset(path: Path, what: str) -> TransitionDataset:
    """The dataset at `path`; a TrainingError saying `what` needed it where it is
    missing or damaged."""
    try:
        return TransitionDataset.load(path)
    except (OSError, ValueError) as error:
        raise TrainingError(f"{what}: {error}") from None


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def check_out(out: Path) -> None:
    """Raises OutputError unless `out` can take a run: a folder (or none yet) that holds
    no finished model or study, unless it is a resumable run (its checkpoint)."""
    check_output_folder(out)
    if not (out / CHECKPOINT_FILE).is_file():
        refuse_finished(
            out,
            instead=f"it is no resumable run (no {CHECKPOINT_FILE}); train into a new --out, "
            f"or fine-tune from it with --set init_from={out}",
        )


def train(
    config: TrainingConfig, out: Path, *, resume: bool = False, progress: bool = True
) -> Trainer:
    """Runs (or resumes) a training run in `out`; returns the trainer at the end."""
    check_out(out)
    with output_lock(out):
        return _train(config, out, resume=resume, progress=progress)


def _train(config: TrainingConfig, out: Path, *, resume: bool, progress: bool) -> Trainer:
    config_path = out / CONFIG_FILE
    if resume:
        if not (out / CHECKPOINT_FILE).is_file():
            raise TrainingError(f"nothing to resume in {out}: no {CHECKPOINT_FILE}")
    elif (out / CHECKPOINT_FILE).is_file():
        raise TrainingError(
            f"{out} already holds a run; resume it (the train command does by itself) or "
            "choose another output directory"
        )
    trainer = Trainer(config, out)
    if resume:
        trainer.load_checkpoint()  # refuses another recipe before anything is written
    atomic_write_text(config_path, recipe_text(config.to_dict()))
    try:
        return _run_episodes(trainer, resume=resume, progress=progress)
    except OutputError as error:  # a full disk: each checkpoint is whole, or the last one
        raise CheckpointWriteError(
            f"{error}; the run in {out} continues from its last checkpoint with the same "
            "command once that can be written (e.g. the disk has room)"
        ) from None


def _run_episodes(trainer: Trainer, *, resume: bool, progress: bool) -> Trainer:
    config = trainer.config
    bar = tqdm(
        total=trainer.total_episodes,
        initial=trainer.next_episode,
        disable=not progress,
        desc=f"train {config.condition}",
        unit="episode",
        file=sys.stderr,
    )
    try:
        while trainer.next_episode < trainer.total_episodes:
            row = trainer.run_episode()
            with deferred_interrupts():
                trainer.save_checkpoint()
            bar.update(1)
            bar.set_postfix(
                kind=row["controller"],
                distance=f"{row['distance_m']:.2f}",
                fell=row["fell"],
                heldout=f"{row['heldout_loss']:.3g}",
            )
            if trainer.next_episode % 5 == 0 or trainer.next_episode == trainer.total_episodes:
                trainer.plot_learning_curve()
    finally:
        bar.close()
    if resume and trainer.next_episode >= trainer.total_episodes:
        # A finished run resumed as it is: its derived files (log, model, expert.json)
        # rewritten from the checkpoint, in case a kill came between their renames.
        trainer.save_checkpoint()
    trainer.plot_learning_curve()
    return trainer


def _parser() -> argparse.ArgumentParser:
    return recipe_parser(__name__, __doc__, "training", "episodes=100 or mpc.planner=icem")


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        check_outputs(parser, args, {"--out": [f"{EXPERTS}/*"]})  # remade or continued there
        set_torch_threads(args.threads)
        check_out(args.out)  # before the recipe is resolved (a stance is optimised)
        config, resume = recipe_for(args.recipe, args.set, args.out)
        trainer = train(config, args.out, resume=resume)
    except (TrainingError, ScenarioError, RecipeError, OutputError, ControllerError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Checkpoints are written after each episode, file by file through renames.
        return interrupted(
            f"the run in {args.out} continues from its last finished episode with the same command"
        )
    mpc_rows = [row for row in trainer.rows if row["controller"] == "mpc"][-10:]
    print(
        f"{trainer.next_episode} episodes in {trainer.elapsed_s / 60:.1f} min; expert in {args.out}"
    )
    if mpc_rows:
        print(
            f"last {len(mpc_rows)} MPC episodes: distance "
            f"{np.mean([r['distance_m'] for r in mpc_rows]):.2f} m, "
            f"{sum(bool(r['fell']) for r in mpc_rows)} falls"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
