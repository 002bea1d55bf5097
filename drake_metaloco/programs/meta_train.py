"""Meta-trains one forward model with a latent per condition (Reptile, Algorithm 3).

    python -m drake_metaloco.meta_train --recipe recipes/meta/four_conditions.yaml --out runs/meta
    python -m drake_metaloco.meta_train --set "experts=[default, slippery]" --out runs/tiny

The recipe (a `MetaTrainingRecipe` as YAML, `--set KEY=VALUE` over it) names the experts
and the Reptile, adapter and planner settings. It reads each expert's transitions
(`dataset.npz`, written by the training command), runs first-order Reptile with one
condition latent per expert, and writes a meta-trained model usable as
`--controller meta:DIR`: `meta_model.pt` (θ*, latents, condition names), `meta.json`
(MPC and adaptation settings, and what made it) and the resolved `recipe.yaml`. With
`pooled: true` it trains the pooled baseline instead, written as an expert.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from drake_metaloco import robot
from drake_metaloco.blocks.controllers import DEFAULT_TORCH_THREADS, set_torch_threads
from drake_metaloco.blocks.controllers.meta_adapter import META_CONFIG_FILE, META_MODEL_FILE
from drake_metaloco.blocks.controllers.mpc import (
    EXPERT_CONFIG_FILE,
    EXPERT_MODEL_FILE,
    load_expert,
    resolve_expert,
    shipped_experts,
)
from drake_metaloco.blocks.observation import OBSERVATION_SIZE, REWARD_INDICES
from drake_metaloco.learning.dataset import TransitionDataset
from drake_metaloco.learning.meta.adaptation import AdaptationConfig
from drake_metaloco.learning.meta.reptile import ReptileConfig, meta_train
from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_mpc_planner
from drake_metaloco.programs.artifacts import atomic_write_text, git_commit, portable_path
from drake_metaloco.programs.recipes import (
    RECIPE_FILE,
    apply_overrides,
    build,
    check_fields,
    read_recipe_file,
    recipe_parser,
    recipe_text,
)
from drake_metaloco.programs.train import DATASET_FILE


class MetaTrainingError(ValueError):
    """Unknown experts, missing datasets or bad settings."""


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
        values["reptile"] = build(ReptileConfig, values.get("reptile") or {}, "reptile")
        values["adaptation"] = build(AdaptationConfig, values.get("adaptation") or {}, "adaptation")
        if not isinstance(values.get("experts", []), list):
            raise MetaTrainingError(f"experts must be a list of names, got {values['experts']!r}")
        return build(cls, values)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def load_expert_datasets(experts: list[str]) -> tuple[list[TransitionDataset], list[Path]]:
    datasets, directories = [], []
    for name in experts:
        try:
            directory = resolve_expert(name)
        except FileNotFoundError:
            raise MetaTrainingError(
                f"no expert {name!r}; shipped experts: {', '.join(shipped_experts()) or 'none'}"
            ) from None
        path = directory / DATASET_FILE
        if not path.is_file():
            raise MetaTrainingError(f"expert {name!r} has no {DATASET_FILE} in {directory}")
        try:
            datasets.append(TransitionDataset.load(path))
        except ValueError as error:
            raise MetaTrainingError(f"cannot read {path}: {error}") from None
        directories.append(directory)
    return datasets, directories


MIRRORED_SUFFIX = "_mirrored"
META_LOG_FILE = "meta_training_log.csv"
META_CURVE_FILE = "meta_learning_curve.png"


@dataclasses.dataclass
class Condition:
    """One meta-training condition: its data and the action-box centre its expert used."""

    name: str
    dataset: TransitionDataset
    nominal_joint_positions: tuple[float, ...] | None


def transitions_after_the_loss(dataset: TransitionDataset, directory: Path) -> TransitionDataset:
    """The transitions of an expert told of a leg loss from the loss on: its own training
    episodes cut at the step its scenario's amputation drew for their seed (an episode
    that ended before it dropped), the episodes it was fine-tuned from kept whole."""
    from drake_metaloco.blocks.perturbations.amputation import random_loss_step
    from drake_metaloco.learning.dataset import TransitionArrays
    from drake_metaloco.learning.planning.sampling import CONTROL_PERIOD_S
    from drake_metaloco.programs.train import LOG_FILE
    from drake_metaloco.programs.train_recipe import TrainingConfig
    from drake_metaloco.scenario import load_scenario

    training = json.loads((directory / EXPERT_CONFIG_FILE).read_text())["training"]
    amputations = load_scenario(TrainingConfig.from_dict(training["config"]).condition).amputations
    if len(amputations) != 1:
        raise MetaTrainingError(f"{directory}: an expert told of a loss needs one amputation")
    (amputation,) = amputations
    with (directory / LOG_FILE).open() as file:
        seeds = [int(row["seed"]) for row in csv.DictReader(file)]
    first_own = dataset.num_episodes - len(seeds)
    if first_own < 0:
        raise MetaTrainingError(f"{directory}: more logged episodes than in its dataset")
    trimmed = TransitionDataset(
        dataset.state_dim, dataset.action_dim, heldout_fraction=dataset.heldout_fraction
    )
    for index in range(dataset.num_episodes):
        episode = dataset.episode(index)
        if index >= first_own:
            seed = seeds[index - first_own]
            start = (
                random_loss_step(amputation.random_start_s, seed)
                if amputation.random_start_s
                else round(amputation.start_s / CONTROL_PERIOD_S)
            )
            if episode.num_transitions <= start:
                continue
            episode = TransitionArrays(*(array[start:] for array in episode))
        trimmed.add_episode(episode.states, episode.actions, episode.next_states)
    return trimmed


def expert_conditions(
    experts: list[str], datasets: list[TransitionDataset], directories: list[Path], mirror: bool
) -> list[Condition]:
    """One condition per expert; with `mirror`, every expert's data mirrored left for
    right too: added to its own condition when the expert's scenario is its own mirror
    image (flat ground: twice the data), else as a condition of its own, NAME_mirrored
    (a push to the other side, the other leg missing), with the mirrored stance."""
    from drake_metaloco.blocks.observation import action_mirror, observation_mirror
    from drake_metaloco.learning.mirror import mirror_dataset, with_mirror_images
    from drake_metaloco.scenario import is_own_mirror_image, load_scenario

    conditions = []
    for name, dataset, directory in zip(experts, datasets, directories, strict=True):
        _, mpc_config = load_expert(directory)
        center = mpc_config.nominal_joint_positions
        if mpc_config.stance_after_loss is not None:
            # An expert told of a loss: its condition is the walk after the loss, in the
            # stance it planned in then (before the loss it walked on four legs, which
            # is the default condition's).
            center = mpc_config.stance_after_loss
            dataset = transitions_after_the_loss(dataset, directory)
        if not mirror:
            conditions.append(Condition(name, dataset, center))
            continue
        condition_name = json.loads((directory / "expert.json").read_text())["training"]["config"][
            "condition"
        ]
        if is_own_mirror_image(load_scenario(condition_name)) and center is None:
            doubled = with_mirror_images(dataset, observation_mirror(), action_mirror())
            conditions.append(Condition(name, doubled, center))
        else:
            mirrored = mirror_dataset(dataset, observation_mirror(), action_mirror())
            mirrored_center = (
                None if center is None else tuple(robot.mirrored_joint_positions(center))
            )
            conditions.append(Condition(name, dataset, center))
            conditions.append(Condition(name + MIRRORED_SUFFIX, mirrored, mirrored_center))
    return conditions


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

    The meta controller plans like the first expert, with `planner_options` merged over
    that expert's (e.g. fewer CEM iterations, to leave time for the adapter).
    """
    if len(set(experts)) != len(experts) or not experts:
        raise MetaTrainingError(f"need distinct experts, got {experts}")
    datasets, directories = load_expert_datasets(experts)
    conditions = expert_conditions(experts, datasets, directories, mirror)
    _, mpc_config = load_expert(directories[0])  # the planner the experts walked with
    # Boxes come from the conditions' centres, not from an expert's loss signal.
    mpc_config = dataclasses.replace(mpc_config, stance_after_loss=None)
    if planner_options:
        mpc_config = _with_planner_options(mpc_config, planner_options)
    adaptation = adaptation or AdaptationConfig()
    out.mkdir(parents=True, exist_ok=True)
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

    commit = git_commit()  # the code that runs, read before a long run lets HEAD move
    start = time.perf_counter()
    meta_model = meta_train(
        [condition.dataset for condition in conditions],
        config,
        condition_names=[condition.name for condition in conditions],
        progress=report,
    )
    wall_time = time.perf_counter() - start
    bar.n = config.outer_iterations
    bar.close()
    recipe = MetaTrainingRecipe(
        list(experts),
        mirror,
        reptile=config,
        adaptation=adaptation,
        planner_options=dict(planner_options or {}),
    )
    provenance = {
        **_provenance(recipe, out, commit, wall_time, directories, conditions),
        "evaluation": {
            key: value
            for key, value in meta_model.metadata.get("meta_training", {}).items()
            if key not in ("config", "loss_history")
        },
    }
    meta_model.metadata["provenance"] = provenance
    meta_model.save(out / META_MODEL_FILE)
    settings = {
        "mpc": mpc_config.to_dict(),
        # The action-box centre of each condition (None: the four-legged pose); the MPC
        # plans in the box of the condition the adapter finds most likely.
        "condition_nominal_joint_positions": {
            condition.name: condition.nominal_joint_positions for condition in conditions
        },
        "adaptation": dataclasses.asdict(adaptation),
        "provenance": provenance,
    }
    (out / META_CONFIG_FILE).write_text(json.dumps(settings, indent=2, default=str) + "\n")
    if log_rows:
        with (out / META_LOG_FILE).open("w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=list(log_rows[-1]), restval="")
            writer.writeheader()
            writer.writerows(log_rows)
        plot_meta_learning_curve(out / META_LOG_FILE, out / META_CURVE_FILE)
    return provenance


def plot_meta_learning_curve(log_path: Path, path: Path) -> None:
    """Each condition's mean inner-loop loss over the outer iterations, from the log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with log_path.open() as file:
        rows = list(csv.DictReader(file))
    names = [name for name in rows[0] if name not in ("iteration", "meta_step")]
    iterations = [int(row["iteration"]) for row in rows]
    figure, axes = plt.subplots(figsize=(7, 4))
    for name in names:
        axes.plot(iterations, [float(row[name]) for row in rows], label=name, linewidth=1)
    axes.set_yscale("log")
    axes.set_xlabel("outer iteration")
    axes.set_ylabel("inner-loop loss (normalised Δs MSE)")
    axes.set_title(f"Reptile: {path.parent.name}")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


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
    datasets, directories = load_expert_datasets(experts)
    conditions = expert_conditions(experts, datasets, directories, mirror)
    _, mpc_config = load_expert(directories[0])
    if planner_options:
        mpc_config = _with_planner_options(mpc_config, planner_options)
    pooled = TransitionDataset(OBSERVATION_SIZE, robot.NUM_JOINTS)
    for condition in conditions:
        for index in range(condition.dataset.num_episodes):
            pooled.add_episode(*condition.dataset.episode(index))
    out.mkdir(parents=True, exist_ok=True)
    commit = git_commit()
    start = time.perf_counter()
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        model = ForwardModel(
            ForwardModelConfig(state_dim=OBSERVATION_SIZE, action_dim=robot.NUM_JOINTS)
        )
    model.set_normalization(pooled)
    losses = fit_forward_model(
        model, pooled, epochs=epochs, generator=torch.Generator().manual_seed(seed)
    )
    wall_time = time.perf_counter() - start
    recipe = MetaTrainingRecipe(
        list(experts),
        mirror,
        pooled=True,
        pooled_epochs=epochs,
        reptile=ReptileConfig(seed=seed),
        planner_options=dict(planner_options or {}),
    )
    provenance = {
        **_provenance(recipe, out, commit, wall_time, directories, conditions),
        "train_loss": losses["train_loss"],
        "heldout_loss": losses["heldout_loss"],
    }
    model.save(out / EXPERT_MODEL_FILE, metadata={"pooled_from": list(experts)})
    expert = {"mpc": mpc_config.to_dict(), "training": provenance}
    (out / EXPERT_CONFIG_FILE).write_text(json.dumps(expert, indent=2) + "\n")
    return provenance


def _with_planner_options(mpc_config: MpcConfig, options: dict[str, Any]) -> MpcConfig:
    """`mpc_config` with `options` merged over its planner options, checked by building
    the planner once."""
    if not isinstance(options, dict):
        raise MetaTrainingError(f"planner_options must be a mapping, got {options!r}")
    settings = mpc_config.to_dict()
    settings["planner_options"] = {**settings["planner_options"], **options}
    try:
        merged = MpcConfig.from_dict(settings)
        make_mpc_planner(
            ForwardModel(ForwardModelConfig(OBSERVATION_SIZE, robot.NUM_JOINTS)),
            merged,
            *robot.action_limits(merged.action_half_range, merged.nominal_joint_positions),
            indices=REWARD_INDICES,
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


def run_recipe(recipe: MetaTrainingRecipe, out: Path) -> tuple[dict[str, Any], str]:
    """Runs a recipe; returns its provenance and a line saying what it wrote."""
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
    parser = recipe_parser(__doc__, "meta-training", "reptile.outer_iterations=20000")
    args = parser.parse_args(argv)
    set_torch_threads(DEFAULT_TORCH_THREADS)
    try:
        values = apply_overrides(read_recipe_file(args.recipe), args.set)
        recipe = MetaTrainingRecipe.from_dict(values)
        provenance, done = run_recipe(recipe, args.out)
    except (MetaTrainingError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{', '.join(recipe.experts)}: {provenance['wall_time_s']:.0f} s; wrote the {done}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
