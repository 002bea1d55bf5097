"""The any-leg controller: a loss detector and the experts told of each leg's loss.

The meta controller must first recognise a loss from transitions (0.08–0.34 s), and the
robot falls within 0.3 s. Here the plant's own cue (`LegLossDetector`) flags the leg at
the control step of the loss, and the expert trained on losing that leg plans from then
on, in its three-legged box. Two legs have experts of their own (front right, rear
left); the other two use the mirror image of their mirror leg's: observation, action
history and warm start mirrored in, the action mirrored out. The first step holds the
targets and nudges the knees', so that a leg missing from the start is found at the next
step, before a blind four-legged step has set the joints moving.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, State

from drake_metaloco.blocks.controllers.base import JointTargetController
from drake_metaloco.blocks.controllers.meta_adapter import MetaAdapterSystem
from drake_metaloco.blocks.leg_loss_detector import LegLossDetector, LegLossDetectorConfig
from drake_metaloco.blocks.motor_fault_detector import MotorFaultDetector
from drake_metaloco.blocks.observation import action_mirror, observation_mirror, reward_indices
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.learning.meta.adaptation import AdaptationConfig, load_parameters_into
from drake_metaloco.learning.models.forward_model import ForwardModel
from drake_metaloco.learning.models.meta_model import MetaModel
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_mpc_planner
from drake_metaloco.learning.planning.planners import Planner
from drake_metaloco.robots import RobotDescription, mirrored_name, robot_description

#: The shipped told experts the `any_leg` controller is made of, by the leg each lost.
ANY_LEG_EXPERTS = {
    "front_right": "leg_loss_front_right_long",
    "rear_left": "leg_loss_rear_left_long",
}
#: Whose four-legged gait it walks before a loss.
ANY_LEG_FOUR_LEGGED = "front_right"
#: The told experts' planner, iCEM 200 × 2 × H 15 (chosen on seeds 50-59; the study rows
#: of `studies.sudden_events` use it as `TOLD_PLANNER_H15`).
ANY_LEG_PLANNER = {"population": 200, "iterations": 2, "horizon": 15}
#: `?acceleration_scale_after_loss=2`: after the loss the told experts' targets accelerate
#: twice as fast (jerk four times), their speed limit kept. On seeds 50-79
#: (`late_leg_loss_time_s`, not the studies'), front right lost mid-walk: 28 of 30 survived
#: against 23 of 30 at the authors' limits (the speed limit 1.5 times as well: 16 of 20 on
#: 60-79); the rear left lost mid-walk: 20 of 20 either way (50-69); a rear right missing
#: from the start: 7 to 9 of 10 on 50-59 at scales 1 to 3. A rear leg missing from the
#: start, `any_leg` on seeds 50-79 at the authors' limits: rear left 24 of 30, rear right
#: 24 of 29; at scale 3: 27 of 30 and 24 of 28 (50-77), the rear left lost mid-walk 27 of
#: 30. What limited it was the first step, planned blind in the four-legged box before the
#: knee can give the loss away: the rear-left told expert planning from that step survived
#: 40 of 40 (50-89), and `any_leg` holding its first step (`LegLossController`'s
#: `hold_first_step`, now the default) 37 of 37 (rear left, 50-86) and 37 of 38 (rear
#: right, 50-87; the one fall at 7.5 s).
ANY_LEG_FASTER_RECOVERY = "acceleration_scale_after_loss=2"
#: The authors' limits after the loss too (`?acceleration_scale_after_loss=1`).
ANY_LEG_AUTHORS_LIMITS = "acceleration_scale_after_loss=1"
#: Each told expert's MPC options in `any_leg`, over its recipe's; the controller's own
#: `?KEY=VALUE` set every expert's. The faster move is kept where it helped on the tuning
#: seeds (above): the front legs; on the rear legs it did not clearly help.
ANY_LEG_MPC_OPTIONS: dict[str, dict[str, float]] = {
    "front_right": {"acceleration_scale_after_loss": 2.0},
    "rear_left": {},
}


@dataclasses.dataclass(frozen=True)
class _Member:
    """Where the controller plans: an expert's planner, maybe in the mirror image."""

    expert: str  # the leg whose told expert plans
    planner: Planner
    mirrored: bool
    model: ForwardModel
    config: MpcConfig  # the settings its planner was made with


class LegLossMpc(JointTargetController):
    """Plans with the told expert of the leg the `lost_legs` input names (the first one
    flagged), in its box around the stance after the loss; before any loss, with the
    four-legged expert in its nominal box.

    The warm start and the frame it was planned in are abstract state in the Context:
    a switch into or out of a mirror image mirrors the warm start too.

    .. pydrake_system::

        name: LegLossMpc
        input_ports:
        - observation
        - commanded_forward_velocity
        - lost_legs
        output_ports:
        - desired_joint_positions

    Args:
        experts: by the leg each was trained to lose, its forward model and MPC settings
            (with `stance_after_loss`). Every other leg must have its mirror leg here.
        four_legged: the leg whose expert walks before any loss.
        first_step_knee_nudge_rad: None: the first control step is planned like every
            other, by the four-legged expert. A number: the first step holds the targets
            and moves each knee's by this much, so that a leg missing from the start is
            found at the next step, before a blind four-legged step has set the joints
            moving.
        device: where the planners run.
        robot: the robot it controls (default: SpotMicro).
    """

    def __init__(
        self,
        experts: Mapping[str, tuple[ForwardModel, MpcConfig]],
        *,
        four_legged: str,
        first_step_knee_nudge_rad: float | None = None,
        fault_aware: bool = False,
        fault_stance: bool = False,
        adaptive_four_legged: tuple[ForwardModel, MpcConfig] | None = None,
        condition_centers: Sequence[tuple[float, ...] | None] | None = None,
        device: str | torch.device = "cpu",
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__(robot=robot)
        robot = self.robot
        _check_experts(experts, four_legged, robot)
        if first_step_knee_nudge_rad is not None and not 0 < first_step_knee_nudge_rad < 0.1:
            raise ValueError(
                "first_step_knee_nudge_rad must be in (0, 0.1) rad, got "
                f"{first_step_knee_nudge_rad}"
            )
        # Added to the held targets at the first step; None: the first step is planned.
        self._first_step_nudge = None
        if first_step_knee_nudge_rad is not None:
            self._first_step_nudge = np.zeros(robot.num_joints)
            self._first_step_nudge[robot.knee_indices] = first_step_knee_nudge_rad
        self._device = torch.device(device)
        self._observation_mirror = observation_mirror(robot)
        self._action_mirror = action_mirror(robot)

        def planner(model: ForwardModel, config: MpcConfig) -> Planner:
            return make_mpc_planner(
                model.to(self._device).eval(),
                config,
                *robot.action_limits(config.action_half_range, config.nominal_joint_positions),
                indices=reward_indices(robot),
                device=self._device,
            )

        after_loss = {
            leg: (model, config.after_loss(), planner(model, config.after_loss()))
            for leg, (model, config) in experts.items()
        }
        model, config = experts[four_legged]
        self._adapted_model_port = None
        if adaptive_four_legged is not None:
            # θ*: a working copy takes the adapter's weights at every step.
            meta_model, config = adaptive_four_legged
            model = ForwardModel(meta_model.config)
            model.load_state_dict(meta_model.state_dict())
            self._adapted_model_port = self.DeclareAbstractInputPort(
                "adapted_model", AbstractValue.Make(object())
            )
        self._four_legged = _Member(four_legged, planner(model, config), False, model, config)
        # With a meta-model: the box centre of each condition its adapter may find.
        self._by_condition = []
        for center in condition_centers or ():
            chosen = (
                config
                if center is None
                else dataclasses.replace(config, nominal_joint_positions=tuple(center))
            )
            self._by_condition.append(
                _Member(four_legged, planner(model, chosen), False, model, chosen)
            )
        self._members = []
        for leg in robot.leg_names:
            source = leg if leg in experts else mirrored_name(leg)
            model, config, told = after_loss[source]
            self._members.append(_Member(source, told, source != leg, model, config))
        self._lost_legs_port = self.DeclareVectorInputPort("lost_legs", len(robot.leg_names))
        # A fault-aware controller plans with each blocked joint's target held at its
        # angle (`MotorFaultDetector`'s `blocked_joints`): the model then predicts a robot
        # whose joint stays where it is, which is what it gets.
        self._blocked_joints_port = (
            self.DeclareVectorInputPort("blocked_joints", robot.num_joints) if fault_aware else None
        )
        self._pinned_planners: dict[tuple, Planner] = {}
        self._fault_stance = fault_stance
        # (warm start, planned in the mirror image) and the step times.
        self._warm_start_index = self.DeclareAbstractState(AbstractValue.Make((None, False)))
        self._step_times_index = self.DeclareAbstractState(AbstractValue.Make([]))

    @property
    def model_evaluations_per_step(self) -> int:
        return max(member.planner.model_evaluations_per_step for member in self._members)

    def member_for(self, lost_legs: np.ndarray) -> _Member:
        """Who plans with these legs flagged lost: the first flagged leg's member."""
        flagged = np.flatnonzero(np.asarray(lost_legs) > 0.5)
        return self._members[flagged[0]] if len(flagged) else self._four_legged

    def NextAction(self, context: Context, history: np.ndarray, state: State) -> np.ndarray:
        if self._first_step_nudge is not None and self.step_index(context) == 0:
            return history[-1] + self._first_step_nudge
        start = time.perf_counter()
        member = self.member_for(self._lost_legs_port.Eval(context))
        adapted = None
        if self._adapted_model_port is not None and member is self._four_legged:
            adapted = self._adapted_model_port.Eval(context)
            if self._by_condition:
                member = self._by_condition[adapted.condition_index]
        observation = np.asarray(self._observation_port.Eval(context))
        if member.mirrored:
            observation = self._observation_mirror(observation)
            history = self._action_mirror(history)
        warm_start, warm_mirrored = context.get_abstract_state(self._warm_start_index).get_value()
        if warm_start is not None and warm_mirrored != member.mirrored:
            warm_start = self._action_mirror(warm_start)
        planner = self._planner_for(context, member, observation)
        latent = None
        if adapted is not None:
            load_parameters_into(member.model, adapted.parameters, adapted.delta_normalization)
            latent = adapted.latent.to(self._device)
        planner.generator.manual_seed(self.seed(context) * 1_000_003 + self.step_index(context))
        planner.warm_start = _fitting(warm_start, planner)
        action = planner.plan(
            torch.tensor(observation, dtype=torch.float32, device=self._device),
            torch.tensor(history, dtype=torch.float32),
            float(self._command_port.Eval(context)[0]),
            latent=latent,
        )
        action = action.cpu().double().numpy()
        if member.mirrored:
            action = self._action_mirror(action)
        state.get_mutable_abstract_state(self._warm_start_index).set_value(
            (planner.warm_start, member.mirrored)
        )
        step_times = context.get_abstract_state(self._step_times_index).get_value()
        elapsed_ms = (time.perf_counter() - start) * 1e3
        state.get_mutable_abstract_state(self._step_times_index).set_value(
            [*step_times, elapsed_ms]
        )
        return action

    def _planner_for(self, context: Context, member: _Member, observation: np.ndarray) -> Planner:
        """`member`'s planner, its box pinned at the angle of each blocked joint (in the
        member's frame: `observation` is already mirrored for a mirrored member). A lost
        leg's locked knee is the told expert's to plan for, not a blocked motor."""
        if self._blocked_joints_port is None:
            return member.planner
        blocked = np.asarray(self._blocked_joints_port.Eval(context)) > 0.5
        lost = np.asarray(self._lost_legs_port.Eval(context)) > 0.5
        blocked[self.robot.knee_indices[lost]] = False
        if member.mirrored:
            blocked = np.abs(self._action_mirror(blocked.astype(float))) > 0.5
        if not blocked.any():
            return member.planner
        joints = np.flatnonzero(blocked)
        angles = np.round(observation[joints], 4)
        key = (id(member), tuple(joints), tuple(angles))
        if key not in self._pinned_planners:
            lower, upper = (bound.cpu().numpy().copy() for bound in _box(member.planner))
            if self._fault_stance:
                from drake_metaloco.programs.stance import blocked_joint_stance

                stance = blocked_joint_stance(self.robot, dict(zip(joints, angles, strict=True)))
                shift = stance - self.robot.nominal_joint_positions()
                lower, upper = lower + shift, upper + shift
            lower[joints] = upper[joints] = angles
            self._pinned_planners[key] = make_mpc_planner(
                member.model,
                member.config,
                lower,
                upper,
                indices=reward_indices(self.robot),
                device=self._device,
            )
        return self._pinned_planners[key]

    def Diagnostics(self, context: Context) -> dict[str, Any]:
        step_times = context.get_abstract_state(self._step_times_index).get_value()
        return {
            "mpc_step_ms_median": float(np.median(step_times)) if step_times else None,
            "mpc_model_evaluations_per_step": self.model_evaluations_per_step,
        }


def _fitting(warm_start: Any, planner: Planner) -> Any:
    """`warm_start` fitted to `planner`'s horizon: the meta-model's four-legged planner and
    the told experts' differ (H 10 and H 15). A longer plan is cut, a shorter one held at
    its last step. On own seeds 70-79, each leg lost at 1-8 s: 38 of 40 survived so, 36 of
    40 with a cold start at the loss."""
    if warm_start is None:
        return None
    shape = tuple(warm_start.shape)
    horizon = planner.horizon
    if len(shape) < 2 or shape[-2] == horizon:
        return warm_start
    if shape[-2] > horizon:
        return warm_start[..., :horizon, :].clone()
    tail = warm_start[..., -1:, :].expand(*shape[:-2], horizon - shape[-2], shape[-1])
    return torch.cat([warm_start, tail], dim=-2)


def _box(planner: Planner) -> tuple[torch.Tensor, torch.Tensor]:
    return planner.sampler.lower, planner.sampler.upper


def _check_experts(
    experts: Mapping[str, tuple[ForwardModel, MpcConfig]], four_legged: str, robot: RobotDescription
) -> None:
    """ValueError naming the problem unless every leg has its own expert or its mirror's,
    each told of its loss, and the four-legged one is among them."""
    for leg in experts:
        robot.leg(leg)  # an unknown leg: a ValueError naming the valid ones
    for leg, (_, config) in experts.items():
        if config.stance_after_loss is None:
            raise ValueError(f"the expert for {leg} has no stance_after_loss: not told of a loss")
    uncovered = [
        leg for leg in robot.leg_names if leg not in experts and mirrored_name(leg) not in experts
    ]
    if uncovered:
        raise ValueError(
            f"no expert for {', '.join(uncovered)} nor for its mirror leg; experts given: "
            f"{', '.join(experts) or 'none'}"
        )
    if four_legged not in experts:
        raise ValueError(
            f"four_legged must be one of {', '.join(experts)} (the experts' legs), got "
            f"{four_legged!r}"
        )


class LegLossController(Diagram):
    """The `any_leg` controller: `LegLossDetector` feeding `LegLossMpc`.

    .. pydrake_system::

        name: LegLossController
        input_ports:
        - observation
        - commanded_forward_velocity
        output_ports:
        - desired_joint_positions
        - lost_legs

    Args: as `LegLossMpc`, and the detector's thresholds; `hold_first_step`: the first
    step holds the targets and nudges the knees' by twice the detector's
    `moved_target_rad` (`LegLossMpc`'s `first_step_knee_nudge_rad`); `fault_aware`: a
    `MotorFaultDetector` tells the MPC which joints are blocked, and it plans with their
    targets held where they are.
    """

    def __init__(
        self,
        experts: Mapping[str, tuple[ForwardModel, MpcConfig]],
        *,
        four_legged: str = ANY_LEG_FOUR_LEGGED,
        hold_first_step: bool = True,
        detector_config: LegLossDetectorConfig | None = None,
        fault_aware: bool = False,
        fault_stance: bool = False,
        four_legged_meta: tuple[MetaModel, MpcConfig, AdaptationConfig] | None = None,
        condition_centers: Sequence[tuple[float, ...] | None] | None = None,
        device: str | torch.device = "cpu",
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__()
        robot = robot if robot is not None else robot_description()
        builder = DiagramBuilder()
        self.detector = builder.AddNamedSystem(
            "leg_loss_detector", LegLossDetector(detector_config, robot=robot)
        )
        # Twice what the detector needs to see a knee's target move.
        nudge = 2 * self.detector.config.moved_target_rad if hold_first_step else None
        self.mpc = builder.AddNamedSystem(
            "mpc",
            LegLossMpc(
                experts,
                four_legged=four_legged,
                first_step_knee_nudge_rad=nudge,
                fault_aware=fault_aware,
                fault_stance=fault_stance,
                adaptive_four_legged=None
                if four_legged_meta is None
                else (four_legged_meta[0].model, four_legged_meta[1]),
                condition_centers=condition_centers,
                device=device,
                robot=robot,
            ),
        )
        self.adapter = None
        if four_legged_meta is not None:
            meta_model, _, adaptation = four_legged_meta
            self.adapter = builder.AddNamedSystem(
                "meta_adapter", MetaAdapterSystem(meta_model, adaptation, robot=robot)
            )
            builder.Connect(
                self.adapter.GetOutputPort("adapted_model"), self.mpc.GetInputPort("adapted_model")
            )
            builder.Connect(
                self.mpc.GetOutputPort("desired_joint_positions"),
                self.adapter.GetInputPort("desired_joint_positions"),
            )
        self.fault_detector = None
        if fault_aware:
            self.fault_detector = builder.AddNamedSystem(
                "motor_fault_detector", MotorFaultDetector(robot)
            )
            builder.Connect(
                self.fault_detector.GetOutputPort("blocked_joints"),
                self.mpc.GetInputPort("blocked_joints"),
            )
            builder.Connect(
                self.mpc.GetOutputPort("desired_joint_positions"),
                self.fault_detector.GetInputPort("desired_joint_positions"),
            )
        builder.Connect(
            self.detector.GetOutputPort("lost_legs"), self.mpc.GetInputPort("lost_legs")
        )
        builder.Connect(
            self.mpc.GetOutputPort("desired_joint_positions"),
            self.detector.GetInputPort("desired_joint_positions"),
        )
        builder.ExportInput(self.mpc.GetInputPort("observation"), "observation")
        builder.ConnectInput("observation", self.detector.GetInputPort("observation"))
        if self.fault_detector is not None:
            builder.ConnectInput("observation", self.fault_detector.GetInputPort("observation"))
        if self.adapter is not None:
            builder.ConnectInput("observation", self.adapter.GetInputPort("observation"))
        builder.ExportInput(
            self.mpc.GetInputPort("commanded_forward_velocity"), "commanded_forward_velocity"
        )
        builder.ExportOutput(
            self.mpc.GetOutputPort("desired_joint_positions"), "desired_joint_positions"
        )
        builder.ExportOutput(self.detector.GetOutputPort("lost_legs"), "lost_legs")
        builder.BuildInto(self)
        self.set_name("any_leg_controller")

    @property
    def robot(self) -> RobotDescription:
        return self.mpc.robot

    def Diagnostics(self, context: Context) -> dict[str, Any]:
        """The MPC's figures and when the detector found a leg lost (None: never)."""
        detected = self.detector.detected_at_step(self.GetSubsystemContext(self.detector, context))
        found = {leg: step for leg, step in detected.items() if step is not None}
        leg, step = min(found.items(), key=lambda item: item[1]) if found else (None, None)
        events = {
            "lost_leg_detected": leg,
            "lost_leg_detected_at_s": None if step is None else step * CONTROL_PERIOD_S,
        }
        if self.fault_detector is not None:
            blocked = self.fault_detector.first_detected_at_step(
                self.GetSubsystemContext(self.fault_detector, context)
            )
            knees = {self.robot.joint_names[i] for i in self.robot.knee_indices}
            lost_knee = {j for j in knees if leg is not None and self.robot.leg_of(j) == leg}
            faults = sorted(
                (step, joint) for joint, step in blocked.items() if joint not in lost_knee
            )
            events["blocked_joint_detected"] = faults[0][1] if faults else None
            events["blocked_joint_detected_at_s"] = (
                faults[0][0] * CONTROL_PERIOD_S if faults else None
            )
            events["blocked_joints_detected"] = len(faults)
        if self.adapter is not None:
            events |= self.adapter.Diagnostics(self.GetSubsystemContext(self.adapter, context))
        return self.mpc.Diagnostics(self.GetSubsystemContext(self.mpc, context)) | events
