"""The learned-model MPC as a 50 Hz LeafSystem, with torch inside."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, State

from drake_metaloco.blocks.controllers.base import JointTargetController
from drake_metaloco.blocks.controllers.registry import (
    model_robot,
    read_model_settings,
    resolve_learned,
    shipped_learned,
)
from drake_metaloco.blocks.observation import observation_names, reward_indices
from drake_metaloco.learning.meta.adaptation import load_parameters_into
from drake_metaloco.learning.models.forward_model import ForwardModel
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_mpc_planner
from drake_metaloco.learning.planning.planners import Planner
from drake_metaloco.robots import RobotDescription, robot_description

EXPERT_MODEL_FILE = "model.pt"
EXPERT_CONFIG_FILE = "expert.json"


class MpcController(JointTargetController):
    """Chooses each action by planning through a learned forward model (Algorithm 2).

    The planner's warm start and the controller's step times are abstract state in the
    Context; the planner's random draws are reseeded from (seed, step) at every step, so
    an episode depends only on its context.

    .. pydrake_system::

        name: MpcController
        input_ports:
        - observation
        - commanded_forward_velocity
        output_ports:
        - desired_joint_positions

    With `adaptive=True` it has one more input port, `adapted_model` (an
    `AdaptationResult` from the meta-adapter): every step it plans with those weights and
    that condition latent.

    With `config.stance_after_loss` it has an input port `amputated` (1 once the
    scenario's lower leg is lost, as the Amputation block outputs): it plans in the box
    around that stance from then on, in the nominal one before.

    Args:
        model: the forward model (its weights may change between episodes, e.g. while
            training; the planner always uses the current ones). For an adaptive MPC, θ*.
        config: planner, options and reward.
        device: where the planner runs ("cpu" or "cuda").
        adaptive: whether the weights and latent come through `adapted_model`.
        condition_centers: for an adaptive MPC, the action-box centre of each meta-training
            condition (None: the config's); it plans in the box of the condition the
            adapter chose, e.g. a three-legged stance once it finds a leg missing.
        robot: the robot it controls (default: SpotMicro).
    """

    def __init__(
        self,
        model: ForwardModel,
        config: MpcConfig,
        *,
        device: str | torch.device = "cpu",
        adaptive: bool = False,
        condition_centers: list[tuple[float, ...] | None] | None = None,
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__(robot=robot)
        _check_mode(
            model, config, self.robot, adaptive=adaptive, condition_centers=condition_centers
        )
        self._device = torch.device(device)
        self._config = config
        self._adaptive = adaptive
        # An adaptive MPC copies the adapted weights into a working copy at every step.
        self._model = (_copy_of(model) if adaptive else model).to(device).eval()
        centers = self._declare_condition_input(condition_centers)
        self._planner = self._make_planner(config)
        self._condition_planners = self._planners_by_condition(centers)
        self._warm_start_index = self.DeclareAbstractState(AbstractValue.Make(None))
        self._step_times_index = self.DeclareAbstractState(AbstractValue.Make([]))

    def _declare_condition_input(
        self, condition_centers: list[tuple[float, ...] | None] | None
    ) -> list[tuple[float, ...] | None]:
        """Declares the input that tells the condition, if any (`adapted_model` for an
        adaptive MPC, `amputated` for an expert told of a loss), and returns the box
        centre of each condition index: the adapter's conditions', or the nominal one
        (index 0) and the stance after the loss (index 1)."""
        self._adapted_model_port = None
        self._amputated_port = None
        if self._adaptive:
            self._adapted_model_port = self.DeclareAbstractInputPort(
                "adapted_model", AbstractValue.Make(object())
            )
            return list(condition_centers or [])
        if self._config.stance_after_loss is not None:
            self._amputated_port = self.DeclareVectorInputPort("amputated", 1)
            return [None, self._config.stance_after_loss]
        return []

    def _planners_by_condition(self, centers: list[tuple[float, ...] | None]) -> list[Planner]:
        """One planner per condition index, in the box around its centre (None: the
        config's), an expert told of a loss with its `after_loss` limits from index 1;
        conditions with the same settings share one planner (and the model)."""
        by_settings = {_planner_key(self._config): self._planner}
        planners = []
        for index, center in enumerate(centers):
            if self._amputated_port is not None and index == 1:
                config = self._config.after_loss()
            elif center is None:
                config = self._config
            else:
                config = dataclasses.replace(self._config, nominal_joint_positions=tuple(center))
            key = _planner_key(config)
            if key not in by_settings:
                by_settings[key] = self._make_planner(config)
            planners.append(by_settings[key])
        return planners

    def _make_planner(self, config: MpcConfig) -> Planner:
        return make_mpc_planner(
            self._model,
            config,
            *self.robot.action_limits(config.action_half_range, config.nominal_joint_positions),
            indices=reward_indices(self.robot),
            device=self._device,
        )

    def action_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the box the MPC plans in, around its config's centre (before
        a condition or a told loss picks another)."""
        return _box(self._planner)

    def condition_action_limits(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(lower, upper) of the box the MPC plans in for each meta-training condition, or
        before and after the loss for an expert told of one (else empty)."""
        return [_box(planner) for planner in self._condition_planners]

    @property
    def model(self) -> ForwardModel:
        return self._model

    @property
    def config(self) -> MpcConfig:
        return self._config

    @property
    def model_evaluations_per_step(self) -> int:
        return self._planner.model_evaluations_per_step

    def NextAction(self, context: Context, history: np.ndarray, state: State) -> np.ndarray:
        start = time.perf_counter()
        observation = torch.tensor(
            self._observation_port.Eval(context), dtype=torch.float32, device=self._device
        )
        command = float(self._command_port.Eval(context)[0])
        planner = self._planner
        latent = None
        condition = None
        if self._adaptive:
            adapted = self._adapted_model_port.Eval(context)
            load_parameters_into(self._model, adapted.parameters, adapted.delta_normalization)
            latent = adapted.latent.to(self._device)
            condition = adapted.condition_index
        elif self._amputated_port is not None:
            condition = int(self._amputated_port.Eval(context)[0] > 0.5)
        if self._condition_planners and condition is not None:
            planner = self._condition_planners[condition]
        planner.generator.manual_seed(self.seed(context) * 1_000_003 + self.step_index(context))
        planner.warm_start = context.get_abstract_state(self._warm_start_index).get_value()
        action = planner.plan(
            observation, torch.tensor(history, dtype=torch.float32), command, latent=latent
        )
        action = action.cpu().double().numpy()
        state.get_mutable_abstract_state(self._warm_start_index).set_value(planner.warm_start)
        step_times = context.get_abstract_state(self._step_times_index).get_value()
        elapsed_ms = (time.perf_counter() - start) * 1e3
        state.get_mutable_abstract_state(self._step_times_index).set_value(
            [*step_times, elapsed_ms]
        )
        return action

    def step_times_ms(self, context: Context) -> list[float]:
        return list(context.get_abstract_state(self._step_times_index).get_value())

    def Diagnostics(self, context: Context) -> dict[str, Any]:
        """Per-episode figures the metrics JSON reports."""
        step_times = self.step_times_ms(context)
        return {
            "mpc_step_ms_median": float(np.median(step_times)) if step_times else None,
            "mpc_model_evaluations_per_step": self.model_evaluations_per_step,
        }


def _check_mode(
    model: ForwardModel,
    config: MpcConfig,
    robot: RobotDescription,
    *,
    adaptive: bool,
    condition_centers: list[tuple[float, ...] | None] | None,
) -> None:
    """Raises ValueError unless the model and the configuration fit the robot and the
    mode (expert, expert told of a loss, adaptive) is one the arguments describe."""
    sizes = (model.config.state_dim, model.config.action_dim)
    needed = (len(observation_names(robot)), robot.num_joints)
    if sizes != needed:
        raise ValueError(
            f"the model maps {model.config.state_dim} states and "
            f"{model.config.action_dim} actions; the {robot.name} needs {needed[0]} and "
            f"{needed[1]}"
        )
    if not adaptive and model.config.latent_dim:
        raise ValueError("a model with a condition latent needs adaptive=True")
    if condition_centers is not None and not adaptive:
        raise ValueError("condition_centers needs adaptive=True")
    if config.stance_after_loss is not None and adaptive:
        raise ValueError(
            "stance_after_loss is for an expert; a meta-controller's "
            "condition centres come from its conditions"
        )


def _copy_of(model: ForwardModel) -> ForwardModel:
    """A separate model with `model`'s weights."""
    copy = ForwardModel(model.config)
    copy.load_state_dict(model.state_dict())
    return copy


def resolve_expert(spec: str) -> Path:
    """The directory of an expert: a name under models/learned/experts, or a path."""
    return resolve_learned(spec, "experts", EXPERT_MODEL_FILE)


def shipped_experts() -> list[str]:
    return shipped_learned("experts", EXPERT_MODEL_FILE)


def load_expert(
    directory: Path, *, device: str = "cpu", robot: RobotDescription | None = None
) -> tuple[ForwardModel, MpcConfig]:
    """The forward model and MPC configuration an expert directory holds; a ValueError
    naming the file and the field where either is missing or wrong, or where the expert
    is another robot's than `robot` (None: any)."""
    model = ForwardModel.load(directory / EXPERT_MODEL_FILE, device=device)
    config_path = directory / EXPERT_CONFIG_FILE
    values = read_model_settings(config_path, ("mpc",))
    robot = robot_description(model_robot(values, config_path, robot))
    try:
        config = MpcConfig.from_dict(
            values["mpc"], num_joints=robot.num_joints, joints_per_leg=robot.joints_per_leg
        )
    except (ValueError, TypeError) as error:
        raise ValueError(f"{config_path}: {error}") from None
    return model, config


def _box(planner: Planner) -> tuple[np.ndarray, np.ndarray]:
    return planner.sampler.lower.cpu().numpy(), planner.sampler.upper.cpu().numpy()


def _planner_key(config: MpcConfig) -> tuple:
    """What makes two planners of one model differ: the box centre and the limits."""
    return (config.nominal_joint_positions, config.max_acceleration, config.max_jerk)
