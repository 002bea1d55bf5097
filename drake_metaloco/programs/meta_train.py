"""Meta-trains one forward model with a latent per condition (Reptile, Algorithm 3).

    python -m drake_metaloco.meta_train --experts default slippery lateral_force damaged_motor \\
        --out models/learned/meta/four_conditions

Reads each expert's transitions (`dataset.npz`, written by the training command), runs
first-order Reptile with one condition latent per expert, and writes a meta-trained
model usable as `--controller meta:DIR`: `meta_model.pt` (θ*, latents, condition names)
and `meta.json` (MPC and adaptation settings, and what made it).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, get_args

import torch
from tqdm import tqdm

from drake_metaloco import robot
from drake_metaloco.blocks.controllers import set_torch_threads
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
from drake_metaloco.learning.meta.reptile import FitDecay, ReptileConfig, meta_train
from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_mpc_planner
from drake_metaloco.programs.train import DATASET_FILE, git_commit


class MetaTrainingError(ValueError):
    """Unknown experts, missing datasets or bad settings."""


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


@dataclasses.dataclass
class Condition:
    """One meta-training condition: its data and the action-box centre its expert used."""

    name: str
    dataset: TransitionDataset
    nominal_joint_positions: tuple[float, ...] | None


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
        # An expert told of a loss plans in its stance once the leg is gone: so does its
        # condition here, whose data are mostly after the loss.
        center = mpc_config.stance_after_loss or mpc_config.nominal_joint_positions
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
    provenance = {
        "command": "python -m drake_metaloco.meta_train --experts "
        + " ".join(experts)
        + f" --iterations {config.outer_iterations} --inner-steps {config.inner_steps}"
        f" --inner-optimizer {config.inner_optimizer} --inner-lr {config.inner_learning_rate}"
        + (
            f" --latent-lr {config.latent_learning_rate}"
            if config.latent_learning_rate is not None
            else ""
        )
        + f" --meta-step {config.meta_step} --latent-dim {config.latent_dim}"
        + f" --loss-units {config.loss_units}"
        + (" --condition-outputs" if config.condition_outputs else "")
        + (" --mirror" if mirror else "")
        + (
            f" --joint-fit-steps {config.joint_fit_steps}"
            f" --joint-fit-lr {config.joint_fit_learning_rate}"
            if config.joint_fit_steps
            else ""
        )
        + (
            f" --latent-fit-steps {config.latent_fit_steps}"
            f" --latent-fit-lr {config.latent_fit_learning_rate}"
            if config.latent_fit_steps
            else ""
        )
        + (
            f" --fit-lr-decay {config.fit_learning_rate_decay}"
            if config.fit_learning_rate_decay != "constant"
            else ""
        )
        + f" --seed {config.seed}"
        + (f" --planner-options '{json.dumps(planner_options)}'" if planner_options else "")
        + (
            f" --adapter-options '{json.dumps(adapter_changes)}'"
            if (adapter_changes := _changed_fields(adaptation, AdaptationConfig()))
            else ""
        )
        + f" --out {out}",
        "git_commit": commit,
        "wall_time_s": round(wall_time, 1),
        "experts": {name: _portable(path) for name, path in zip(experts, directories, strict=True)},
        "transitions": {condition.name: len(condition.dataset) for condition in conditions},
        "reptile": dataclasses.asdict(config),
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
        with (out / "meta_training_log.csv").open("w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=list(log_rows[-1]), restval="")
            writer.writeheader()
            writer.writerows(log_rows)
    return provenance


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
        raise MetaTrainingError(f"--pooled-epochs must be at least 1, got {epochs}")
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
    provenance = {
        "command": "python -m drake_metaloco.meta_train --pooled --experts "
        + " ".join(experts)
        + f" --pooled-epochs {epochs} --seed {seed}"
        + (" --mirror" if mirror else "")
        + (f" --planner-options '{json.dumps(planner_options)}'" if planner_options else "")
        + f" --out {out}",
        "git_commit": commit,
        "wall_time_s": round(wall_time, 1),
        "experts": {name: _portable(path) for name, path in zip(experts, directories, strict=True)},
        "transitions": {condition.name: len(condition.dataset) for condition in conditions},
        "train_loss": losses["train_loss"],
        "heldout_loss": losses["heldout_loss"],
    }
    model.save(out / EXPERT_MODEL_FILE, metadata={"pooled_from": list(experts)})
    expert = {"mpc": mpc_config.to_dict(), "training": provenance}
    (out / EXPERT_CONFIG_FILE).write_text(json.dumps(expert, indent=2) + "\n")
    return provenance


def _portable(path: Path) -> str:
    """A path relative to the working directory where it lies below it (no machine paths)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _with_planner_options(mpc_config: MpcConfig, options: dict[str, Any]) -> MpcConfig:
    """`mpc_config` with `options` merged over its planner options, checked by building
    the planner once."""
    if not isinstance(options, dict):
        raise MetaTrainingError(f"--planner-options must be a JSON object, got {options!r}")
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
        raise MetaTrainingError(f"invalid --planner-options {options}: {error}") from None
    return merged


def adaptation_config(options: dict[str, Any] | None) -> AdaptationConfig:
    """The adapter's settings: `options` (JSON from --adapter-options) over the defaults."""
    if options is None:
        return AdaptationConfig()
    if not isinstance(options, dict):
        raise MetaTrainingError(f"--adapter-options must be a JSON object, got {options!r}")
    valid = [field.name for field in dataclasses.fields(AdaptationConfig)]
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise MetaTrainingError(
            f"unknown --adapter-options {', '.join(unknown)}; valid: {', '.join(valid)}"
        )
    try:
        return AdaptationConfig(**options)
    except (TypeError, ValueError) as error:
        raise MetaTrainingError(f"invalid --adapter-options {options}: {error}") from None


def _changed_fields(value: Any, default: Any) -> dict[str, Any]:
    """The fields of dataclass `value` that differ from `default`'s."""
    return {
        field.name: getattr(value, field.name)
        for field in dataclasses.fields(value)
        if getattr(value, field.name) != getattr(default, field.name)
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--experts",
        nargs="+",
        required=True,
        help="shipped expert names or expert directories, one per condition",
    )
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--iterations", type=int, default=5000, help="outer iterations")
    parser.add_argument("--inner-steps", type=int, default=10)
    parser.add_argument("--inner-optimizer", choices=("sgd", "adam"), default="adam")
    parser.add_argument("--inner-lr", type=float, default=1e-3, help="inner learning rate")
    parser.add_argument(
        "--latent-lr",
        type=float,
        default=None,
        help="inner learning rate of the condition latents (default: --inner-lr)",
    )
    parser.add_argument("--meta-step", type=float, default=0.3, help="β, decayed linearly")
    parser.add_argument("--latent-dim", type=int, default=10)
    parser.add_argument(
        "--loss-units",
        choices=("pooled", "condition"),
        default="pooled",
        help="measure each condition's error in the shared normalisation (pooled, the "
        "authors') or in the condition's own spread per state entry (condition)",
    )
    parser.add_argument(
        "--condition-outputs",
        action="store_true",
        help="give each condition its own output normalisation (its Δs mean and spread), "
        "stored with its latent",
    )
    parser.add_argument(
        "--joint-fit-steps",
        type=int,
        default=0,
        help="after the outer loop, train θ* and the latents together for this many Adam "
        "steps, the conditions in turn (default 0: θ* as Reptile left it)",
    )
    parser.add_argument("--joint-fit-lr", type=float, default=1e-4)
    parser.add_argument(
        "--latent-fit-steps",
        type=int,
        default=0,
        help="after the outer loop, fit each condition's latent to the frozen θ* with this "
        "many Adam steps (default 0: keep the latents the inner loops left)",
    )
    parser.add_argument("--latent-fit-lr", type=float, default=0.01)
    parser.add_argument(
        "--fit-lr-decay",
        choices=get_args(FitDecay),
        default="constant",
        help="the joint and latent fits' learning rate: constant, or linearly to zero",
    )
    parser.add_argument(
        "--mirror",
        action="store_true",
        help="add every expert's data mirrored left for right: to its own condition when "
        "its scenario is symmetric, else as a condition NAME_mirrored",
    )
    parser.add_argument(
        "--pooled",
        action="store_true",
        help="instead of meta-training: one model with no latents on all the experts' data "
        "pooled, written as an expert (the baseline of how much of the meta row is data)",
    )
    parser.add_argument("--pooled-epochs", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--planner-options",
        type=json.loads,
        default=None,
        help="the meta controller's planner options as JSON, merged over the first expert's,"
        " e.g. '{\"iterations\": 3}'",
    )
    parser.add_argument(
        "--adapter-options",
        type=json.loads,
        default=None,
        help="the meta-adapter's settings (AdaptationConfig fields) as JSON, over the "
        "defaults, e.g. '{\"learning_rate\": 1e-4}'",
    )
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    set_torch_threads(args.threads)
    try:
        if args.pooled:
            provenance = run_pooled_training(
                args.experts,
                args.out,
                epochs=args.pooled_epochs,
                seed=args.seed,
                mirror=args.mirror,
                planner_options=args.planner_options,
            )
            done = f"pooled model (held-out loss {provenance['heldout_loss']:.4f}) in {args.out}"
        else:
            config = ReptileConfig(
                outer_iterations=args.iterations,
                inner_steps=args.inner_steps,
                inner_optimizer=args.inner_optimizer,
                inner_learning_rate=args.inner_lr,
                latent_learning_rate=args.latent_lr,
                meta_step=args.meta_step,
                latent_dim=args.latent_dim,
                loss_units=args.loss_units,
                condition_outputs=args.condition_outputs,
                joint_fit_steps=args.joint_fit_steps,
                joint_fit_learning_rate=args.joint_fit_lr,
                latent_fit_steps=args.latent_fit_steps,
                latent_fit_learning_rate=args.latent_fit_lr,
                fit_learning_rate_decay=args.fit_lr_decay,
                seed=args.seed,
            )
            provenance = run_meta_training(
                args.experts,
                args.out,
                config,
                adaptation=adaptation_config(args.adapter_options),
                planner_options=args.planner_options,
                mirror=args.mirror,
            )
            done = f"meta-trained model in {args.out / META_MODEL_FILE}"
    except (MetaTrainingError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"{', '.join(args.experts)}: {provenance['wall_time_s']:.0f} s; wrote the {done}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
