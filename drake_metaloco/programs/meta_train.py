"""Meta-trains one forward model with a latent per condition (Reptile, Algorithm 3).

    python -m drake_metaloco.meta_train --recipe recipes/meta/four_conditions.yaml --out runs/meta
    python -m drake_metaloco.meta_train --set "experts=[default, slippery]" --out runs/tiny

The recipe (a `MetaTrainingRecipe` as YAML, `--set KEY=VALUE` over it) names the experts
and the Reptile, adapter and planner settings. It reads each expert's transitions
(`dataset.npz`, written by the training command), runs first-order Reptile with one
condition latent per expert, and writes a meta-trained model usable as
`--controller meta:DIR`: `meta_model.pt` (θ*, latents, condition names), `meta.json`
(its robot, MPC and adaptation settings, and what made it) and the resolved `recipe.yaml`.
With `pooled: true` it trains the pooled baseline instead, written as an expert.

A meta-model is of its experts' robot (each expert.json's `robot`; experts of different
robots are refused), and its controller loads for that robot only.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from drake_metaloco.blocks.controllers import set_torch_threads
from drake_metaloco.blocks.controllers.meta_adapter import META_CONFIG_FILE, META_MODEL_FILE
from drake_metaloco.blocks.controllers.mpc import (
    EXPERT_CONFIG_FILE,
    EXPERT_MODEL_FILE,
    load_expert,
)
from drake_metaloco.blocks.observation import observation_names, reward_indices
from drake_metaloco.learning.dataset import TransitionDataset
from drake_metaloco.learning.meta.adaptation import AdaptationConfig
from drake_metaloco.learning.meta.reptile import ReptileConfig, meta_train
from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig
from drake_metaloco.learning.models.meta_model import MetaModel
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_mpc_planner
from drake_metaloco.programs.artifacts import (
    FINISHED_MODEL_FILES,
    atomic_write_csv,
    atomic_write_file,
    atomic_write_text,
    check_output_folder,
    deferred_interrupts,
    git_commit,
    interrupted,
    output_lock,
    portable_path,
    refuse_finished,
    written_mark,
    written_since,
)
from drake_metaloco.programs.meta_conditions import (
    Condition,
    MetaTrainingError,
    expert_conditions,
    experts_robot,
    load_expert_datasets,
    resolve_experts,
)
from drake_metaloco.programs.meta_outputs import (  # noqa: F401 (this module's before)
    META_CURVE_FILE,
    META_LOG_FILE,
    complete_missing_curve,
    plot_meta_learning_curve,
)
from drake_metaloco.programs.output_paths import META_MODELS, check_outputs
from drake_metaloco.programs.recipes import (
    RECIPE_FILE,
    apply_overrides,
    build,
    check_fields,
    read_recipe_file,
    recipe_parser,
    recipe_text,
)
from drake_metaloco.robots import RobotDescription


@dataclasses.dataclass
class MetaTrainingRecipe:
    """Every setting of a meta-training run (the module docstring says how it is given)."""

    #: Shipped expert names or expert directories, one per condition.
    experts: list[str] = dataclasses.field(default_factory=list)
    #: Every expert's data mirrored left for right too: added to its own condition when its
    #: scenario is symmetric, else as a condition NAME_mirrored.
    mirror: bool = False
    #: Instead of meta-training: one model with no latents on all the experts' data
    #: pooled, written as an expert (the baseline of how much of the meta row is data).
    pooled: bool = False
    pooled_epochs: int = 60
    reptile: ReptileConfig = dataclasses.field(default_factory=ReptileConfig)
    adaptation: AdaptationConfig = dataclasses.field(default_factory=AdaptationConfig)
    #: The meta controller's planner options, over the first expert's (e.g. fewer CEM
    #: iterations, to leave time for the adapter).
    planner_options: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.experts or len(set(self.experts)) != len(self.experts):
            raise MetaTrainingError(f"need distinct experts, got {self.experts}")
        if self.pooled_epochs < 1:
            raise MetaTrainingError(f"pooled_epochs must be at least 1, got {self.pooled_epochs}")
        if not isinstance(self.planner_options, dict):
            raise MetaTrainingError(
                f"planner_options must be a mapping, got {self.planner_options!r}"
            )

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> MetaTrainingRecipe:
        check_fields(cls, values)
        values = dict(values)
        reptile = values.get("reptile") or {}
        values["reptile"] = build(ReptileConfig, reptile, "reptile", REPTILE_SIZES)
        values["adaptation"] = build(AdaptationConfig, values.get("adaptation") or {}, "adaptation")
        if not isinstance(values.get("experts", []), list):
            raise MetaTrainingError(f"experts must be a list of names, got {values['experts']!r}")
        return build(cls, values, ranges={"pooled_epochs": (1, 10_000)})

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


#: The range of each size of the Reptile settings, checked before anything is allocated:
#: the shipped recipes use latents of 10, batches of 500 and up to 20 000 iterations.
REPTILE_SIZES = {
    "latent_dim": (1, 1000),
    "inner_batch_size": (1, 1_000_000),
    "outer_iterations": (1, 10_000_000),
    "inner_steps": (1, 10_000),
    "joint_fit_steps": (0, 10_000_000),
    "latent_fit_steps": (0, 10_000_000),
    "log_every": (1, 10_000_000),
}


def run_meta_training(
    experts: list[str],
    out: Path,
    config: ReptileConfig,
    *,
    adaptation: AdaptationConfig | None = None,
    planner_options: dict[str, Any] | None = None,
    mirror: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Meta-trains on the experts' data and writes the meta-trained model to `out`.

    The meta controller is of the experts' robot and plans like the first expert, with
    `planner_options` merged over that expert's (e.g. fewer CEM iterations, to leave time
    for the adapter).
    """
    if len(set(experts)) != len(experts) or not experts:
        raise MetaTrainingError(f"need distinct experts, got {experts}")
    robot, directories, conditions, mpc_config = _conditions_and_planner(
        experts, mirror, planner_options
    )
    # Boxes come from the conditions' centres, not from an expert's loss signal.
    mpc_config = dataclasses.replace(mpc_config, stance_after_loss=None)
    adaptation = adaptation or AdaptationConfig()
    out.mkdir(parents=True, exist_ok=True)
    commit = git_commit()  # the code that runs, read before a long run lets HEAD move
    start = time.perf_counter()
    meta_model, log_rows = _meta_train_with_progress(conditions, config, progress)
    wall_time = time.perf_counter() - start
    recipe = MetaTrainingRecipe(
        list(experts),
        mirror,
        reptile=config,
        adaptation=adaptation,
        planner_options=dict(planner_options or {}),
    )
    with deferred_interrupts():  # the model's files, all of them, before a Ctrl-C ends it
        provenance = _provenance(recipe, out, commit, wall_time, directories, conditions)
        provenance["evaluation"] = {
            key: value
            for key, value in meta_model.metadata.get("meta_training", {}).items()
            if key not in ("config", "loss_history")
        }
        meta_model.metadata["provenance"] = provenance
        atomic_write_file(out / META_MODEL_FILE, meta_model.save)
        # The log before meta.json, the curve after it: a folder with meta.json has its
        # log, and a rerun plots a curve a kill left out (complete_missing_curve).
        if log_rows:
            # A column per condition: a row lacks the conditions no inner loop drew since
            # the last one (an empty cell).
            columns = ["iteration", "meta_step", *(condition.name for condition in conditions)]
            atomic_write_csv(out / META_LOG_FILE, log_rows, columns)
        _write_meta_settings(out, robot, mpc_config, conditions, adaptation, provenance)
        if log_rows:
            plot_meta_learning_curve(out / META_LOG_FILE, out / META_CURVE_FILE)
    return provenance


def _write_meta_settings(
    out: Path,
    robot: RobotDescription,
    mpc_config: MpcConfig,
    conditions: list[Condition],
    adaptation: AdaptationConfig,
    provenance: dict[str, Any],
) -> None:
    """meta.json: the meta controller's robot, planner and adapter settings, and provenance."""
    settings = {
        "robot": robot.name,
        "mpc": mpc_config.to_dict(),
        # The action-box centre of each condition (None: the four-legged pose); the MPC
        # plans in the box of the condition the adapter finds most likely.
        "condition_nominal_joint_positions": {
            condition.name: condition.nominal_joint_positions for condition in conditions
        },
        "adaptation": dataclasses.asdict(adaptation),
        "provenance": provenance,
    }
    atomic_write_text(out / META_CONFIG_FILE, json.dumps(settings, indent=2, default=str) + "\n")


def _meta_train_with_progress(
    conditions: list[Condition], config: ReptileConfig, progress: bool
) -> tuple[MetaModel, list[dict[str, Any]]]:
    """Reptile on the conditions' data, its iterations on a progress bar (if `progress`);
    returns the meta-model and the log: each iteration's inner-loop loss per condition."""
    bar = tqdm(
        total=config.outer_iterations,
        disable=not progress,
        desc="reptile",
        unit="iteration",
        file=sys.stderr,
    )
    log_rows: list[dict[str, Any]] = []

    def report(iteration: int, info) -> None:
        losses = {name: float(value) for name, value in info["losses"].items()}
        log_rows.append({"iteration": iteration, "meta_step": info["meta_step"], **losses})
        bar.n = iteration
        bar.set_postfix({name: f"{value:.3g}" for name, value in losses.items()})
        bar.refresh()

    try:
        meta_model = meta_train(
            [condition.dataset for condition in conditions],
            config,
            condition_names=[condition.name for condition in conditions],
            progress=report,
        )
        bar.n = config.outer_iterations
    finally:
        bar.close()  # before an interruption's line, not on its line
    return meta_model, log_rows


def run_pooled_training(
    experts: list[str],
    out: Path,
    *,
    epochs: int,
    seed: int = 0,
    mirror: bool = False,
    planner_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One forward model, no latents, trained on every expert's data pooled: an expert of
    all conditions, the baseline that tells how much of the meta row is data. Written as
    an expert (`model.pt`, `expert.json`), usable as `--controller expert:DIR`."""
    from drake_metaloco.learning.models.forward_model import fit_forward_model

    if len(set(experts)) != len(experts) or not experts:
        raise MetaTrainingError(f"need distinct experts, got {experts}")
    if epochs < 1:
        raise MetaTrainingError(f"pooled_epochs must be at least 1, got {epochs}")
    robot, directories, conditions, mpc_config = _conditions_and_planner(
        experts, mirror, planner_options
    )
    state_dim, action_dim = len(observation_names(robot)), robot.num_joints
    pooled = TransitionDataset(state_dim, action_dim)
    for condition in conditions:
        for index in range(condition.dataset.num_episodes):
            pooled.add_episode(*condition.dataset.episode(index))
    out.mkdir(parents=True, exist_ok=True)
    commit = git_commit()
    start = time.perf_counter()
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        model = ForwardModel(ForwardModelConfig(state_dim=state_dim, action_dim=action_dim))
    model.set_normalization(pooled)
    losses = fit_forward_model(
        model, pooled, epochs=epochs, generator=torch.Generator().manual_seed(seed)
    )
    recipe = MetaTrainingRecipe(
        list(experts),
        mirror,
        pooled=True,
        pooled_epochs=epochs,
        reptile=ReptileConfig(seed=seed),
        planner_options=dict(planner_options or {}),
    )
    wall_time = time.perf_counter() - start
    with deferred_interrupts():  # the model's files, all of them, before a Ctrl-C ends it
        provenance = {
            **_provenance(recipe, out, commit, wall_time, directories, conditions),
            "train_loss": losses["train_loss"],
            "heldout_loss": losses["heldout_loss"],
        }
        metadata = {"pooled_from": list(experts)}
        atomic_write_file(out / EXPERT_MODEL_FILE, lambda path: model.save(path, metadata=metadata))
        expert = {"robot": robot.name, "mpc": mpc_config.to_dict(), "training": provenance}
        atomic_write_text(out / EXPERT_CONFIG_FILE, json.dumps(expert, indent=2) + "\n")
    return provenance


def _conditions_and_planner(
    experts: list[str], mirror: bool, planner_options: dict[str, Any] | None
) -> tuple[RobotDescription, list[Path], list[Condition], MpcConfig]:
    """The experts' robot (one for all, else a MetaTrainingError naming them), their
    directories, their conditions (their data, `mirror`ed by the robot's mirror if asked)
    and the planner the first expert walked with, `planner_options` merged over its own."""
    directories = resolve_experts(experts)
    robot = experts_robot(experts, directories)
    datasets = load_expert_datasets(experts, directories)
    conditions = expert_conditions(experts, datasets, directories, mirror, robot)
    _, mpc_config = load_expert(directories[0], robot=robot)
    if planner_options:
        mpc_config = _with_planner_options(mpc_config, planner_options, robot)
    return robot, directories, conditions, mpc_config


def _with_planner_options(
    mpc_config: MpcConfig, options: dict[str, Any], robot: RobotDescription
) -> MpcConfig:
    """`mpc_config` with `options` merged over its planner options, checked by building
    the planner once (for `robot`)."""
    if not isinstance(options, dict):
        raise MetaTrainingError(f"planner_options must be a mapping, got {options!r}")
    settings = mpc_config.to_dict()
    settings["planner_options"] = {**settings["planner_options"], **options}
    try:
        merged = MpcConfig.from_dict(settings)
        make_mpc_planner(
            ForwardModel(ForwardModelConfig(len(observation_names(robot)), robot.num_joints)),
            merged,
            *robot.action_limits(merged.action_half_range, merged.nominal_joint_positions),
            indices=reward_indices(robot),
        )
    except (TypeError, ValueError) as error:
        raise MetaTrainingError(f"invalid planner_options {options}: {error}") from None
    return merged


def _provenance(
    recipe: MetaTrainingRecipe,
    out: Path,
    commit: str,
    wall_time: float,
    directories: list[Path],
    conditions: list[Condition],
) -> dict[str, Any]:
    """What made a model: its resolved recipe (also written beside it as recipe.yaml), the
    command that remakes it, the code, the time and the data it took."""
    atomic_write_text(out / RECIPE_FILE, recipe_text(recipe.to_dict()))
    return {
        "command": f"python -m drake_metaloco.meta_train --recipe {out / RECIPE_FILE} --out {out}",
        "recipe": recipe.to_dict(),
        "git_commit": commit,
        "wall_time_s": round(wall_time, 1),
        "experts": {
            name: portable_path(path)
            for name, path in zip(recipe.experts, directories, strict=True)
        },
        "transitions": {condition.name: len(condition.dataset) for condition in conditions},
    }


def check_out(out: Path) -> None:
    """Raises OutputError unless `out` can take a new model: a meta-training run cannot
    be continued, so a folder holding a finished model or study is never written."""
    check_output_folder(out)
    refuse_finished(out, instead="choose a new --out (to remake it there, remove it first)")


def run_recipe(recipe: MetaTrainingRecipe, out: Path) -> tuple[dict[str, Any], str]:
    """Runs a recipe; returns its provenance and a line saying what it wrote."""
    check_out(out)
    with output_lock(out):
        return _run_recipe(recipe, out)


def _run_recipe(recipe: MetaTrainingRecipe, out: Path) -> tuple[dict[str, Any], str]:
    if recipe.pooled:
        provenance = run_pooled_training(
            recipe.experts,
            out,
            epochs=recipe.pooled_epochs,
            seed=recipe.reptile.seed,
            mirror=recipe.mirror,
            planner_options=recipe.planner_options,
        )
        return provenance, f"pooled model (held-out loss {provenance['heldout_loss']:.4f}) in {out}"
    provenance = run_meta_training(
        recipe.experts,
        out,
        recipe.reptile,
        adaptation=recipe.adaptation,
        planner_options=recipe.planner_options,
        mirror=recipe.mirror,
    )
    return provenance, f"meta-trained model in {out / META_MODEL_FILE}"


def main(argv: list[str] | None = None) -> int:
    parser = recipe_parser(__name__, __doc__, "meta-training", "reptile.outer_iterations=20000")
    args = parser.parse_args(argv)
    mark = written_mark()
    try:
        check_outputs(parser, args, {"--out": [f"{META_MODELS}/*"]})  # remade there
        set_torch_threads(args.threads)
        if (args.out / META_CURVE_FILE).is_file():  # finished: refused before the recipe
            check_out(args.out)
        check_output_folder(args.out)
        values = apply_overrides(read_recipe_file(args.recipe), args.set)
        recipe = MetaTrainingRecipe.from_dict(values)
        completed = complete_missing_curve(
            args.out, recipe_text(_as_written(recipe).to_dict()), META_CONFIG_FILE
        )
        if completed is not None:
            print(completed)
            return 0
        provenance, done = run_recipe(recipe, args.out)
    except (MetaTrainingError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return interrupted(_interrupted_line(args.out, written_since(mark)))
    print(f"{', '.join(recipe.experts)}: {provenance['wall_time_s']:.0f} s; wrote the {done}")
    return 0


def _as_written(recipe: MetaTrainingRecipe) -> MetaTrainingRecipe:
    """`recipe` as a meta-training run records it (recipe.yaml): its pooled_epochs unused."""
    if recipe.pooled:
        return recipe
    return dataclasses.replace(recipe, pooled_epochs=MetaTrainingRecipe.pooled_epochs)


def _interrupted_line(out: Path, written: list[str]) -> str:
    """What an interrupted run leaves in `out`, from the files it wrote."""
    if any(Path(name).name in FINISHED_MODEL_FILES for name in written):
        return f"the model was written whole in {out} before the interrupt took effect"
    return f"no model written in {out} (it is written at the end)"


if __name__ == "__main__":
    sys.exit(main())
