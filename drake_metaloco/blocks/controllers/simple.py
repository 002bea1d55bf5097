"""Controllers without learning: `stand` and `random`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from pydrake.systems.framework import Context, State

from drake_metaloco.blocks.controllers.base import CONTROL_PERIOD_S, JointTargetController
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_action_sampler
from drake_metaloco.robots import RobotDescription


class StandController(JointTargetController):
    """Holds the nominal standing pose, or `nominal_joint_positions` (e.g. a three-legged
    stance) when given."""

    def __init__(
        self,
        *,
        nominal_joint_positions: Sequence[float] | None = None,
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__(robot=robot)
        self._pose = (
            self.robot.nominal_joint_positions()
            if nominal_joint_positions is None
            else np.asarray(nominal_joint_positions, dtype=float)
        )

    def NextAction(self, context: Context, history: np.ndarray, state: State) -> np.ndarray:
        return self._pose.copy()


class RandomController(JointTargetController):
    """Random joint targets under the MPC's velocity, acceleration and jerk limits.

    Model-based RL needs it for its first episodes. The draw at each step depends only
    on the context's seed and the step index, so a seed gives one episode.
    """

    def __init__(
        self,
        *,
        constrained: bool = True,
        action_half_range: tuple[float, ...] | None = None,
        nominal_joint_positions: Sequence[float] | None = None,
        robot: RobotDescription | None = None,
    ) -> None:
        super().__init__(robot=robot)
        config = MpcConfig(constrained=constrained, control_period_s=CONTROL_PERIOD_S)
        self._sampler = make_action_sampler(
            *self.robot.action_limits(action_half_range, nominal_joint_positions), config
        )
        self._generator = torch.Generator()  # scratch: reseeded from the context every step

    def NextAction(self, context: Context, history: np.ndarray, state: State) -> np.ndarray:
        self._generator.manual_seed(self.seed(context) * 1_000_003 + self.step_index(context))
        sequences = self._sampler.sample(
            torch.tensor(history, dtype=torch.float32), 1, 1, generator=self._generator
        )
        return sequences[0, 0].double().numpy()
