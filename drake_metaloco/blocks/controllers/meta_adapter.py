"""The online meta-adapter (Algorithm 4) as a 50 Hz LeafSystem, and the `meta:` controller.

At every control step the adapter adds the last transition (s, a, s′) to a window of the
past K, scores every condition latent with the meta-trained weights θ*, picks the most
likely condition and adapts θ and its latent from (θ*, C_i*) on the window. The adapted
model reaches the MPC through the `adapted_model` port.

The two updates are periodic unrestricted updates at the same ticks, which Drake runs
simultaneously: the MPC at step k plans with the model adapted on transitions up to
step k − 1, 20 ms old (on a robot the adaptation's own compute time would cost that too).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    State,
)

from drake_metaloco.blocks.controllers.base import CONTROL_PERIOD_S
from drake_metaloco.blocks.controllers.mpc import MpcController
from drake_metaloco.blocks.controllers.registry import (
    model_robot,
    read_model_settings,
    resolve_learned,
    shipped_learned,
)
from drake_metaloco.blocks.observation import OBSERVATION_SIZE, observation_names
from drake_metaloco.learning.meta.adaptation import AdaptationConfig, AdaptationResult, MetaAdapter
from drake_metaloco.learning.models.meta_model import MetaModel
from drake_metaloco.learning.planning.mpc_config import (
    MpcConfig,
    joint_angles_or_none,
    with_planner_overrides,
)
from drake_metaloco.learning.settings import build
from drake_metaloco.robots import RobotDescription, robot_description

META_MODEL_FILE = "meta_model.pt"
META_CONFIG_FILE = "meta.json"


@dataclasses.dataclass(frozen=True)
class TransitionWindow:
    """The adapter's memory: the last observation and the past K transitions."""

    previous_observation: np.ndarray | None = None
    states: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, OBSERVATION_SIZE)))
    actions: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros((0, robot_description().num_joints))
    )
    next_states: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros((0, OBSERVATION_SIZE))
    )

    @classmethod
    def empty(cls, state_size: int, action_size: int) -> TransitionWindow:
        """The window before the first step, for states and actions of these sizes."""
        return cls(
            states=np.zeros((0, state_size)),
            actions=np.zeros((0, action_size)),
            next_states=np.zeros((0, state_size)),
        )

    def appended(
        self, observation: np.ndarray, action: np.ndarray, window: int
    ) -> TransitionWindow:
        if self.previous_observation is None:
            return dataclasses.replace(self, previous_observation=observation)
        return TransitionWindow(
            previous_observation=observation,
            states=np.vstack([self.states, self.previous_observation])[-window:],
            actions=np.vstack([self.actions, action])[-window:],
            next_states=np.vstack([self.next_states, observation])[-window:],
        )


class MetaAdapterSystem(LeafSystem):
    """Algorithm 4 at 50 Hz: which condition is this, and the model adapted to it.

    .. pydrake_system::

        name: MetaAdapterSystem
        input_ports:
        - observation
        - desired_joint_positions
        output_ports:
        - adapted_model
        - condition_likelihoods

    `desired_joint_positions` is the MPC's output: the action held since the last step.
    `condition_likelihoods` sums to one, one entry per meta-training condition.

    Args:
        meta_model: θ*, the condition latents and their names.
        config: window K, inner steps, learning rate, what is adapted.
        robot: the robot whose observations and actions it reads (default: SpotMicro).
    """

    def __init__(
        self,
        meta_model: MetaModel,
        config: AdaptationConfig | None = None,
        *,
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__()
        robot = robot if robot is not None else robot_description()
        self._adapter = MetaAdapter(meta_model, config)
        self._config = self._adapter.config
        self._condition_names = tuple(meta_model.condition_names)
        state_size, action_size = len(observation_names(robot)), robot.num_joints
        self._observation_port = self.DeclareVectorInputPort("observation", state_size)
        self._action_port = self.DeclareVectorInputPort("desired_joint_positions", action_size)
        window = TransitionWindow.empty(state_size, action_size)
        initial = self._adapter.adapt(window.states, window.actions, window.next_states)
        self._window_index = self.DeclareAbstractState(AbstractValue.Make(window))
        self._result_index = self.DeclareAbstractState(AbstractValue.Make(initial))
        self._log_index = self.DeclareAbstractState(AbstractValue.Make(()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(CONTROL_PERIOD_S, 0.0, self._Adapt)
        self.DeclareStateOutputPort("adapted_model", self._result_index)
        self.DeclareVectorOutputPort(
            "condition_likelihoods",
            len(self._condition_names),
            self.CalcConditionLikelihoods,
            prerequisites_of_calc={self.abstract_state_ticket(self._result_index)},
        )

    @property
    def condition_names(self) -> tuple[str, ...]:
        return self._condition_names

    @property
    def meta_model(self) -> MetaModel:
        return self._adapter.meta_model

    @property
    def config(self) -> AdaptationConfig:
        return self._config

    @property
    def window(self) -> int:
        return self._config.window

    @property
    def inner_steps(self) -> int:
        return self._config.inner_steps

    def step_log(self, context: Context) -> tuple:
        """(time, likelihoods, step ms) of every step so far."""
        return context.get_abstract_state(self._log_index).get_value()

    def _Adapt(self, context: Context, state: State) -> None:
        start = time.perf_counter()
        window = context.get_abstract_state(self._window_index).get_value()
        window = window.appended(
            self._observation_port.Eval(context).copy(),
            self._action_port.Eval(context).copy(),
            self._adapter.memory,
        )
        previous = context.get_abstract_state(self._result_index).get_value()
        belief = previous.likelihoods if previous.transitions else None
        result = self._adapter.adapt(window.states, window.actions, window.next_states, belief)
        elapsed_ms = (time.perf_counter() - start) * 1e3
        state.get_mutable_abstract_state(self._window_index).set_value(window)
        state.get_mutable_abstract_state(self._result_index).set_value(result)
        log = context.get_abstract_state(self._log_index).get_value()
        entry = (context.get_time(), result.likelihoods.cpu().numpy(), elapsed_ms)
        state.get_mutable_abstract_state(self._log_index).set_value((*log, entry))

    def CalcConditionLikelihoods(self, context: Context, output: BasicVector) -> None:
        result: AdaptationResult = context.get_abstract_state(self._result_index).get_value()
        output.SetFromVector(result.likelihoods.cpu().numpy())

    def Diagnostics(self, context: Context) -> dict[str, Any]:
        log = self.step_log(context)
        if not log:
            return {}
        times, likelihoods, step_ms = zip(*log, strict=True)
        likelihoods = np.asarray(likelihoods)
        chosen = likelihoods.argmax(axis=1)
        return {
            "adapter_step_ms_median": float(np.median(step_ms)),
            "condition_times_s": np.asarray(times),
            "condition_likelihoods": likelihoods,
            "condition_names": list(self._condition_names),
            "most_likely_condition_share": {
                name: float(np.mean(chosen == i)) for i, name in enumerate(self._condition_names)
            },
        }


class MetaController(Diagram):
    """The `meta:` controller: the meta-adapter feeding an adaptive MPC.

    .. pydrake_system::

        name: MetaController
        input_ports:
        - observation
        - commanded_forward_velocity
        output_ports:
        - desired_joint_positions
        - condition_likelihoods
    """

    def __init__(
        self,
        meta_model: MetaModel,
        mpc_config: MpcConfig,
        adaptation_config: AdaptationConfig | None = None,
        *,
        condition_centers: list[tuple[float, ...] | None] | None = None,
        device: str = "cpu",
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__()
        builder = DiagramBuilder()
        self.adapter = builder.AddNamedSystem(
            "meta_adapter", MetaAdapterSystem(meta_model, adaptation_config, robot=robot)
        )
        self.mpc = builder.AddNamedSystem(
            "mpc",
            MpcController(
                meta_model.model,
                mpc_config,
                device=device,
                adaptive=True,
                condition_centers=condition_centers,
                robot=robot,
            ),
        )
        builder.Connect(
            self.adapter.GetOutputPort("adapted_model"), self.mpc.GetInputPort("adapted_model")
        )
        builder.Connect(
            self.mpc.GetOutputPort("desired_joint_positions"),
            self.adapter.GetInputPort("desired_joint_positions"),
        )
        builder.ExportInput(self.mpc.GetInputPort("observation"), "observation")
        builder.ConnectInput("observation", self.adapter.GetInputPort("observation"))
        builder.ExportInput(
            self.mpc.GetInputPort("commanded_forward_velocity"), "commanded_forward_velocity"
        )
        builder.ExportOutput(
            self.mpc.GetOutputPort("desired_joint_positions"), "desired_joint_positions"
        )
        builder.ExportOutput(
            self.adapter.GetOutputPort("condition_likelihoods"), "condition_likelihoods"
        )
        builder.BuildInto(self)
        self.set_name("meta_controller")

    @property
    def robot(self) -> RobotDescription:
        """The robot it controls."""
        return self.mpc.robot

    def Diagnostics(self, context: Context) -> dict[str, Any]:
        mpc_context = self.GetSubsystemContext(self.mpc, context)
        adapter_context = self.GetSubsystemContext(self.adapter, context)
        return self.mpc.Diagnostics(mpc_context) | self.adapter.Diagnostics(adapter_context)


def resolve_meta_model(spec: str) -> Path:
    """The directory of a meta-trained model: a name under models/learned/meta, or a path."""
    return resolve_learned(spec, "meta", META_MODEL_FILE)


def shipped_meta_models() -> list[str]:
    return shipped_learned("meta", META_MODEL_FILE)


def load_meta_controller(
    directory: Path,
    *,
    device: str = "cpu",
    adaptation_overrides: dict | None = None,
    planner_overrides: dict | None = None,
    robot: RobotDescription | None = None,
) -> MetaController:
    """The meta controller a directory holds, for `robot` (default: SpotMicro; a
    ValueError if the model is another robot's); `adaptation_overrides` (AdaptationConfig
    fields) replace the shipped adapter settings, e.g. {"inner_steps": 0};
    `planner_overrides` the planner and its options, e.g. {"horizon": 20}."""
    robot = robot if robot is not None else robot_description()
    meta_model, mpc_config, adaptation, centers = load_meta_parts(
        directory,
        device=device,
        adaptation_overrides=adaptation_overrides,
        planner_overrides=planner_overrides,
        robot=robot,
    )
    return MetaController(
        meta_model, mpc_config, adaptation, condition_centers=centers, device=device, robot=robot
    )


def load_meta_parts(
    directory: Path,
    *,
    device: str = "cpu",
    adaptation_overrides: dict | None = None,
    planner_overrides: dict | None = None,
    robot: RobotDescription | None = None,
) -> tuple[MetaModel, MpcConfig, AdaptationConfig, list[tuple[float, ...] | None] | None]:
    """What `load_meta_controller` builds its controller from: θ* with its latents, the
    MPC settings, the adapter settings and each condition's box centre (None: none), with
    the same overrides and errors."""
    robot = robot if robot is not None else robot_description()
    meta_model = MetaModel.load(directory / META_MODEL_FILE, device=device)
    config_path = directory / META_CONFIG_FILE
    values = read_model_settings(config_path, ("mpc", "adaptation"))
    model_robot(values, config_path, robot)
    centers = None
    try:
        mpc_config = MpcConfig.from_dict(
            values["mpc"], num_joints=robot.num_joints, joints_per_leg=robot.joints_per_leg
        )
        adaptation = build(AdaptationConfig, values["adaptation"], "adaptation")
        by_condition = values.get("condition_nominal_joint_positions")
        if by_condition is not None:
            if not isinstance(by_condition, dict):
                raise ValueError(
                    f"condition_nominal_joint_positions must be a mapping, got {by_condition!r}"
                )
            centers = [
                joint_angles_or_none(
                    by_condition[name], f"the box centre of {name!r}", robot.num_joints
                )
                for name in meta_model.condition_names
            ]
    except KeyError as error:
        raise ValueError(
            f"{config_path}: condition_nominal_joint_positions has no {error}"
        ) from None
    except (ValueError, TypeError) as error:
        raise ValueError(f"{config_path}: {error}") from None
    mpc_config = with_planner_overrides(mpc_config, planner_overrides or {})
    if adaptation_overrides:
        try:
            adaptation = dataclasses.replace(adaptation, **adaptation_overrides)
        except (ValueError, TypeError) as error:
            raise ValueError(f"adapter options {adaptation_overrides}: {error}") from None
    return meta_model, mpc_config, adaptation, centers
