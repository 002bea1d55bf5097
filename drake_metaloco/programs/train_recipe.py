"""The training recipe: every setting of an expert's run, and the MPC training uses."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal, get_args

from drake_metaloco import robot
from drake_metaloco.blocks.observation import REWARD_INDICES
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_reward
from drake_metaloco.learning.planning.options import DEFAULT_PLANNER
from drake_metaloco.learning.planning.reward import WalkingReward
from drake_metaloco.programs.output_paths import OutputError
from drake_metaloco.programs.recipes import (
    RECIPE_FILE,
    RecipeError,
    apply_overrides,
    build,
    check_fields,
    check_range,
    read_recipe_file,
)
from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import MAX_SEED, ScenarioError, check_duration, load_scenario

CHECKPOINT_FILE = "checkpoint.pt"
CONFIG_FILE = RECIPE_FILE


class CheckpointWriteError(OutputError):
    """A checkpoint (or a file derived from it) that could not be written mid-run, e.g. on
    a full disk: the run stops with exit 2, and the same command continues it from its
    last checkpoint once the disk has room."""


class TrainingError(ValueError):
    """Bad arguments, or a checkpoint that does not belong to this run."""


DEFAULT_EPISODES = 80
MAX_EPISODES = 100_000
#: Episode seeds are seed * 100 000 + episode, within a scenario's seed range.
MAX_TRAINING_SEED = (MAX_SEED - 2 * MAX_EPISODES) // 100_000
ThreeLegStance = Literal["none", "always", "after-loss"]
THREE_LEG_STANCES = get_args(ThreeLegStance)


@dataclasses.dataclass
class TrainingConfig:
    """A training recipe: every setting of a run (see the module docstring)."""

    condition: str = "default"
    episodes: int = DEFAULT_EPISODES
    random_episodes: int = 20
    episode_duration_s: float = 10.0
    seed: int = 0
    epochs_per_episode: int = 5
    batch_size: int = 256
    learning_rate: float = 1e-3
    heldout_fraction: float = 0.1
    mpc: MpcConfig = dataclasses.field(default_factory=MpcConfig)
    # Fine-tuning: start from this expert's weights (a shipped name or a directory) and,
    # with `init_data`, from its dataset too.
    init_from: str | None = None
    init_data: bool = False
    # Centre the action box on the stance that maximises the support margin without the
    # condition's amputated lower leg (`python -m drake_metaloco.stance`): always, or
    # after-loss (the nominal pose until the leg is lost, told by the amputation block).
    # `resolved()` writes the angles into `mpc`.
    three_leg_stance: ThreeLegStance = "none"

    def __post_init__(self) -> None:
        check_range(self.episodes, "episodes", 0, MAX_EPISODES)
        check_range(self.random_episodes, "random_episodes", 1, MAX_EPISODES)
        check_range(self.seed, "seed", 0, MAX_TRAINING_SEED)
        check_range(self.epochs_per_episode, "epochs_per_episode", 1, 10_000)
        check_range(self.batch_size, "batch_size", 1, 1_000_000)
        check_range(self.learning_rate, "learning_rate", 0.0, 1.0, above_low=True)
        check_range(self.heldout_fraction, "heldout_fraction", 0.0, 0.9)
        try:
            check_duration(self.episode_duration_s, "episode_duration_s")
        except ScenarioError as error:
            raise TrainingError(str(error)) from None
        if self.init_data and self.init_from is None:
            raise TrainingError("init_data needs init_from")
        if self.three_leg_stance not in THREE_LEG_STANCES:
            raise TrainingError(
                f"three_leg_stance must be one of {', '.join(THREE_LEG_STANCES)}, "
                f"got {self.three_leg_stance!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"mpc": self.mpc.to_dict()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainingConfig:
        """A recipe from any subset of the fields: the rest are the defaults, the MPC's
        planner options those of its planner's budget (`options.planner_budget`)."""
        check_fields(cls, values)
        values = dict(values)
        mpc = values.get("mpc") or {}
        check_fields(MpcConfig, mpc, "mpc")
        mpc = dict(mpc)
        base = default_mpc_config(mpc.get("planner", DEFAULT_PLANNER)).to_dict()
        reward_options = mpc.get("reward_options") or {}
        if not isinstance(reward_options, dict):
            raise TrainingError(f"mpc.reward_options must be a mapping, got {reward_options!r}")
        mpc["reward_options"] = base["reward_options"] | reward_options
        try:
            values["mpc"] = _checked_reward_options(MpcConfig.from_dict(base | mpc))
        except RecipeError:
            raise  # it names the field already
        except ValueError as error:
            raise TrainingError(f"mpc: {error}") from None
        config = build(cls, values)
        load_scenario(config.condition)  # the name must exist
        return config

    def resolved(self) -> TrainingConfig:
        """The recipe with the three-legged stance's joint angles filled in."""
        if self.three_leg_stance == "none":
            return self
        field = (
            "nominal_joint_positions" if self.three_leg_stance == "always" else "stance_after_loss"
        )
        if getattr(self.mpc, field) is not None:
            return self
        stance = tuple(_three_leg_stance(load_scenario(self.condition)))
        return dataclasses.replace(self, mpc=dataclasses.replace(self.mpc, **{field: stance}))


DEFAULT_REWARD_OPTIONS = {"height_target": robot.WALKING_BASE_HEIGHT_M}


def default_mpc_config(
    planner: str = DEFAULT_PLANNER,
    *,
    constrained: bool = True,
    reward_options: dict[str, Any] | None = None,
    action_half_range: Sequence[float] | None = None,
    nominal_joint_positions: Sequence[float] | None = None,
    stance_after_loss: Sequence[float] | None = None,
) -> MpcConfig:
    """The MPC that training uses unless told otherwise (see the README for why): the
    planner at its budget (`options.planner_budget`)."""
    try:
        config = MpcConfig.from_dict(
            {
                "planner": planner,
                "reward_options": DEFAULT_REWARD_OPTIONS | (reward_options or {}),
                "constrained": constrained,
                "action_half_range": action_half_range,
                "nominal_joint_positions": nominal_joint_positions,
                "stance_after_loss": stance_after_loss,
            }
        )
    except ValueError as error:
        raise TrainingError(str(error)) from None
    return _checked_reward_options(config)


def _checked_reward_options(config: MpcConfig) -> MpcConfig:
    """`config` if its reward options are valid (its planner's: `MpcConfig.from_dict`),
    else TrainingError."""
    valid = sorted(
        f.name
        for f in dataclasses.fields(WalkingReward)
        if f.init and f.name != "indices" and not f.name.startswith("_")
    )
    unknown = sorted(set(config.reward_options) - set(valid))
    if unknown:
        raise TrainingError(
            f"unknown reward options {', '.join(unknown)}; valid: {', '.join(valid)}"
        )
    try:
        make_reward(config, REWARD_INDICES)
    except (TypeError, ValueError) as error:
        raise TrainingError(f"invalid reward options: {error}") from None
    return config


def _three_leg_stance(scenario) -> list[float]:
    """The optimised stance for the one lower leg the scenario amputates (at any time)."""
    from drake_metaloco.programs.stance import optimize_three_leg_stance

    legs = [a.leg for a in scenario.amputations]
    if len(legs) != 1:
        raise TrainingError("three_leg_stance needs a condition with one leg amputated")
    robot = robot_description(scenario.robot)
    return [float(v) for v in optimize_three_leg_stance(legs[0], robot=robot).joint_positions]


def recipe_for(recipe: Path | None, overrides: list[str], out: Path) -> tuple[TrainingConfig, bool]:
    """The resolved recipe of a run in `out`, and whether it continues one there: with no
    recipe file, a run already in `out` continues under its own recipe."""
    resume = (out / CHECKPOINT_FILE).is_file()
    if resume and recipe is None and not (out / CONFIG_FILE).is_file():
        raise TrainingError(
            f"{out} holds a {CHECKPOINT_FILE} but not its recipe ({CONFIG_FILE}): continue it "
            "with the recipe it was made with (--recipe FILE), or train into a new --out"
        )
    source = out / CONFIG_FILE if resume and recipe is None else recipe
    values = apply_overrides(read_recipe_file(source), overrides)
    return TrainingConfig.from_dict(values).resolved(), resume
