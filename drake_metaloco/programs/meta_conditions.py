"""Meta-training's conditions from the experts: their robot, their data, mirrored, cut at
a loss."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

from drake_metaloco.blocks.controllers.mpc import (
    EXPERT_CONFIG_FILE,
    load_expert,
    resolve_expert,
    shipped_experts,
)
from drake_metaloco.blocks.controllers.registry import model_robot, read_model_settings
from drake_metaloco.blocks.observation import action_mirror, observation_mirror
from drake_metaloco.blocks.perturbations.amputation import random_loss_step
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.learning.dataset import TransitionArrays, TransitionDataset
from drake_metaloco.learning.mirror import mirror_dataset, with_mirror_images
from drake_metaloco.programs.train import DATASET_FILE, LOG_FILE
from drake_metaloco.programs.train_recipe import TrainingConfig
from drake_metaloco.robots import RobotDescription, robot_description
from drake_metaloco.scenario import is_own_mirror_image, load_scenario


class MetaTrainingError(ValueError):
    """Unknown experts, missing datasets or bad settings."""


def resolve_experts(experts: list[str]) -> list[Path]:
    """The experts' directories (a MetaTrainingError naming an unknown one)."""
    directories = []
    for name in experts:
        try:
            directories.append(resolve_expert(name))
        except FileNotFoundError:
            raise MetaTrainingError(
                f"no expert {name!r}; shipped experts: {', '.join(shipped_experts()) or 'none'}"
            ) from None
    return directories


def experts_robot(experts: list[str], directories: list[Path]) -> RobotDescription:
    """The robot of a meta-model: its experts' (each expert.json's `robot`, the SpotMicro
    where it has none). Experts of different robots are refused (a MetaTrainingError
    naming each expert and its robot): one model maps one robot's states and actions."""
    robots = {}
    for name, directory in zip(experts, directories, strict=True):
        path = directory / EXPERT_CONFIG_FILE
        try:
            robots[name] = model_robot(read_model_settings(path, ("mpc",)), path)
        except ValueError as error:
            raise MetaTrainingError(str(error)) from None
    if len(set(robots.values())) > 1:
        raise MetaTrainingError(
            "the experts are of different robots ("
            + ", ".join(f"{name}: {robot}" for name, robot in robots.items())
            + "); a meta-model is of one robot: choose experts of the same robot"
        )
    try:
        return robot_description(next(iter(robots.values())))
    except ValueError as error:
        raise MetaTrainingError(f"expert {experts[0]!r}: {error}") from None


def load_expert_datasets(experts: list[str], directories: list[Path]) -> list[TransitionDataset]:
    """Each expert's transitions (a MetaTrainingError naming a missing or bad file)."""
    datasets = []
    for name, directory in zip(experts, directories, strict=True):
        path = directory / DATASET_FILE
        if not path.is_file():
            raise MetaTrainingError(f"expert {name!r} has no {DATASET_FILE} in {directory}")
        try:
            datasets.append(TransitionDataset.load(path))
        except ValueError as error:
            raise MetaTrainingError(f"cannot read {path}: {error}") from None
    return datasets


def expert_condition(directory: Path) -> str:
    """The condition an expert was trained in, as its expert.json's training recipe says
    (a MetaTrainingError naming the file where it does not)."""
    path = directory / EXPERT_CONFIG_FILE
    training = read_model_settings(path, ("training",))["training"]
    try:
        return TrainingConfig.from_dict(training["config"]).condition
    except (KeyError, TypeError, ValueError) as error:
        raise MetaTrainingError(f"{path}: no readable training.config ({error})") from None


MIRRORED_SUFFIX = "_mirrored"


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

    amputations = load_scenario(expert_condition(directory)).amputations
    if len(amputations) != 1:
        raise MetaTrainingError(f"{directory}: an expert told of a loss needs one amputation")
    (amputation,) = amputations
    try:
        with (directory / LOG_FILE).open() as file:
            seeds = [int(row["seed"]) for row in csv.DictReader(file)]
    except (OSError, KeyError, ValueError, TypeError) as error:
        raise MetaTrainingError(
            f"cannot read the episodes' seeds from {directory / LOG_FILE}: {error}"
        ) from None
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
    experts: list[str],
    datasets: list[TransitionDataset],
    directories: list[Path],
    mirror: bool,
    robot: RobotDescription | None = None,
) -> list[Condition]:
    """One condition per expert of `robot` (default: SpotMicro); with `mirror`, every
    expert's data mirrored left for right too (the robot's mirror): added to its own
    condition when the expert's scenario is its own mirror image (flat ground: twice the
    data), else as a condition of its own, NAME_mirrored (a push to the other side, the
    other leg missing), with the mirrored stance."""

    robot = robot if robot is not None else robot_description()
    observations, actions = observation_mirror(robot), action_mirror(robot)
    conditions = []
    for name, dataset, directory in zip(experts, datasets, directories, strict=True):
        _, mpc_config = load_expert(directory, robot=robot)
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
        if is_own_mirror_image(load_scenario(expert_condition(directory))) and center is None:
            doubled = with_mirror_images(dataset, observations, actions)
            conditions.append(Condition(name, doubled, center))
        else:
            mirrored = mirror_dataset(dataset, observations, actions)
            mirrored_center = (
                None if center is None else tuple(robot.mirrored_joint_positions(center))
            )
            conditions.append(Condition(name, dataset, center))
            conditions.append(Condition(name + MIRRORED_SUFFIX, mirrored, mirrored_center))
    return conditions
