"""From a configuration to a planner: the one place that maps MPC settings to objects.

An `MpcConfig` is what an expert ships besides its weights (in `expert.json`): the
planner and its options, the reward's weights and the action limits. It is plain data,
so training, evaluation and the Drake MPC block build the same planner from it. Its
planner options are checked and typed by `options.checked_planner_options`, whether they
come from a file (`MpcConfig.from_dict`) or a controller's name (`with_planner_overrides`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import torch

from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.learning.planning import make_planner
from drake_metaloco.learning.planning.options import (
    DEFAULT_PLANNER,
    MAX_MODEL_ROWS_PER_STEP,
    check_planner_budget,
    checked_planner_options,
    planner_budget,
)
from drake_metaloco.learning.planning.planners import Planner
from drake_metaloco.learning.planning.reward import StateIndices, WalkingReward
from drake_metaloco.learning.planning.sampling import ConstrainedActionSampler
from drake_metaloco.learning.settings import check_fields, check_range, check_types

#: The joint counts settings are checked against unless the caller gives its robot's
#: (`MpcConfig.from_dict(..., num_joints=..., joints_per_leg=...)`): the default robot's,
#: the SpotMicro's. This package knows no robot; the robot side passes its description's.
DEFAULT_NUM_JOINTS = 12
DEFAULT_JOINTS_PER_LEG = 3


@dataclasses.dataclass
class MpcConfig:
    """The planner, its options and the reward, at the paper's 50 Hz.

    The default is the planner that walked on this 2-core machine, CEM at its budget
    (`options.planner_budget`: 10 000 model rows per step, as random shooting's).
    """

    planner: str = DEFAULT_PLANNER
    planner_options: dict[str, Any] = dataclasses.field(
        default_factory=lambda: planner_budget(DEFAULT_PLANNER)
    )
    reward_options: dict[str, Any] = dataclasses.field(default_factory=dict)
    constrained: bool = True
    control_period_s: float = CONTROL_PERIOD_S
    max_velocity: float = 8.0
    max_acceleration: float = 80.0
    max_jerk: float = 8000.0
    # Half-width of the joint-target box around the nominal pose, one per joint of a leg
    # (hip roll, hip pitch, knee); None is the robot's own box (the SpotMicro's: the
    # authors').
    action_half_range: tuple[float, ...] | None = None
    # Centre of that box, one angle per joint in the robot's joint order; None is the
    # four-legged nominal pose. A three-legged stance (`drake_metaloco.programs.stance`) goes here.
    nominal_joint_positions: tuple[float, ...] | None = None
    # The box centre once the scenario's lower leg is lost (a three-legged stance), for an
    # expert that is told of the loss (the MPC block's `amputated` input): it walks in
    # the nominal pose until then. None: one box throughout.
    stance_after_loss: tuple[float, ...] | None = None
    # After that loss, the joint targets may accelerate this many times faster (their jerk
    # by its square), to reach the new stance sooner; their speed limit, the servos',
    # stays. At least 1: below it the jerk limit could not stop an acceleration
    # (`sampling.py`).
    acceleration_scale_after_loss: float = 1.0

    def to_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        # Written only where it changes something: the settings saved before it read the same.
        if values["acceleration_scale_after_loss"] == 1.0:
            del values["acceleration_scale_after_loss"]
        return values

    def after_loss(self) -> MpcConfig:
        """The settings an expert told of a loss plans with once it is told: the box
        around `stance_after_loss`, the acceleration and jerk limits scaled by
        `acceleration_scale_after_loss`."""
        if self.stance_after_loss is None:
            raise ValueError("these settings have no stance_after_loss: not told of a loss")
        scale = self.acceleration_scale_after_loss
        return dataclasses.replace(
            self,
            nominal_joint_positions=self.stance_after_loss,
            max_acceleration=self.max_acceleration * scale,
            max_jerk=self.max_jerk * scale**2,
        )

    @classmethod
    def from_dict(
        cls,
        values: dict[str, Any],
        where: str = "mpc",
        *,
        num_joints: int = DEFAULT_NUM_JOINTS,
        joints_per_leg: int = DEFAULT_JOINTS_PER_LEG,
    ) -> MpcConfig:
        """The settings `values` hold (a recipe's `mpc`, an expert.json's); a ValueError
        naming the field (`where`.NAME) for an unknown one, a wrong type or range, or
        the planner option. Without `planner_options`: the planner's budget. The action
        box takes `joints_per_leg` half-widths and its centres `num_joints` angles: the
        robot's counts, which its caller gives (by default the SpotMicro's)."""
        check_fields(cls, values, where)
        values = dict(values)  # the caller's mapping is left as it was
        _check_joint_counts(num_joints, joints_per_leg)
        if values.get("action_half_range") is not None:
            try:
                half_range = tuple(float(v) for v in values["action_half_range"])
            except (TypeError, ValueError):
                half_range = ()
            if len(half_range) != joints_per_leg or not all(0 < v < math.inf for v in half_range):
                raise ValueError(
                    f"action_half_range needs {joints_per_leg} positive numbers, one per "
                    f"joint of a leg (hip roll, hip pitch, knee), got "
                    f"{values['action_half_range']!r}"
                )
            values["action_half_range"] = half_range
        for name in ("nominal_joint_positions", "stance_after_loss"):
            values[name] = joint_angles_or_none(values.get(name), name, num_joints)
        # After the angles' own checks above (which take any sequence, an array too).
        check_types(cls, values, where)
        for name in ("control_period_s", "max_velocity", "max_acceleration", "max_jerk"):
            if name in values:
                check_range(values[name], f"{where}.{name}", 0.0, math.inf, above_low=True)
        if "acceleration_scale_after_loss" in values:
            name = f"{where}.acceleration_scale_after_loss"
            check_acceleration_scale(values["acceleration_scale_after_loss"], name)
        planner = values.get("planner", DEFAULT_PLANNER)
        if "planner_options" not in values:
            values["planner_options"] = planner_budget(planner)
        values["planner_options"] = checked_planner_options(planner, values["planner_options"])
        check_planner_budget(planner, values["planner_options"])
        return cls(**values)


#: The largest `acceleration_scale_after_loss`: at 10 times the authors' 80 rad/s² a
#: target reaches the 8 rad/s speed limit within half a control step, so only that is left.
MAX_ACCELERATION_SCALE_AFTER_LOSS = 10.0


def check_acceleration_scale(value: Any, name: str = "mpc.acceleration_scale_after_loss") -> None:
    """A RecipeError naming `name` unless `value` is in [1, 10]."""
    check_range(value, name, 1.0, MAX_ACCELERATION_SCALE_AFTER_LOSS)


def with_planner_overrides(config: MpcConfig, overrides: dict[str, Any]) -> MpcConfig:
    """`config` with `planner` and planner options replaced (e.g. a controller name's
    `?planner=icem&horizon=20`), checked as a file's are; another planner than the
    configured one starts from its own defaults."""
    if not overrides:
        return config
    overrides = dict(overrides)
    planner = overrides.pop("planner", config.planner)
    options = dict(config.planner_options) if planner == config.planner else {}
    checked = checked_planner_options(planner, overrides)
    check_planner_budget(planner, options | checked)  # before the planner allocates
    return dataclasses.replace(config, planner=planner, planner_options=options | checked)


def _check_joint_counts(num_joints: int, joints_per_leg: int) -> None:
    """ValueError unless the counts are positive integers, the one a multiple of the other."""
    counts = {"num_joints": num_joints, "joints_per_leg": joints_per_leg}
    if not all(type(v) is int and v >= 1 for v in counts.values()) or num_joints % joints_per_leg:
        raise ValueError(f"joint counts must be positive, whole legs' worth, got {counts}")


def joint_angles_or_none(
    values: Any, what: str, num_joints: int = DEFAULT_NUM_JOINTS
) -> tuple[float, ...] | None:
    """`num_joints` finite joint angles (rad) as a tuple, or None; ValueError naming
    `what` else."""
    if values is None:
        return None
    try:
        angles = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        angles = ()
    if len(angles) != num_joints or not all(np.isfinite(angles)):
        raise ValueError(f"{what} needs {num_joints} finite joint angles (rad), got {values!r}")
    return angles


def make_action_sampler(
    lower: np.ndarray,
    upper: np.ndarray,
    config: MpcConfig,
    device: str | torch.device = "cpu",
) -> ConstrainedActionSampler:
    """The sampler of the action box and the servo limits (paper III-A2)."""
    return ConstrainedActionSampler(
        lower,
        upper,
        dt=config.control_period_s,
        max_velocity=config.max_velocity,
        max_acceleration=config.max_acceleration,
        max_jerk=config.max_jerk,
        constrained=config.constrained,
        device=device,
    )


def make_reward(config: MpcConfig, indices: StateIndices) -> WalkingReward:
    """The reward `config` describes, on states laid out as `indices` say."""
    return WalkingReward(indices=indices, **dict(config.reward_options))


def make_mpc_planner(
    model: torch.nn.Module,
    config: MpcConfig,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    indices: StateIndices,
    device: str | torch.device = "cpu",
    seed: int = 0,
) -> Planner:
    """The planner `config` describes, around `model`, on `device`."""
    sampler = make_action_sampler(lower, upper, config, device)
    planner = make_planner(
        config.planner,
        model=model,
        reward=make_reward(config, indices),
        sampler=sampler,
        device=device,
        seed=seed,
        **config.planner_options,
    )
    # Checked here, where the planner is made: its first step would fail for memory.
    rows = planner.model_evaluations_per_step
    if rows > MAX_MODEL_ROWS_PER_STEP:
        raise ValueError(
            f"the planner's options {config.planner_options} make {rows} model rows per "
            f"step; at most {MAX_MODEL_ROWS_PER_STEP}"
        )
    return planner
