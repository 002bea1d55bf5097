"""Controllers without learning: `stand` and `random`."""

from __future__ import annotations

import numpy as np
import torch
from pydrake.systems.framework import Context

from drake_metaloco import robot
from drake_metaloco.controllers.base import CONTROL_PERIOD_S, JointTargetController
from drake_metaloco.learning.sampling import ConstrainedActionSampler


def make_action_sampler(
    *, constrained: bool = True, device: str = "cpu"
) -> ConstrainedActionSampler:
    """The sampler the MPC and the random controller share: the action box and servo limits."""
    return ConstrainedActionSampler(
        robot.action_lower_limits(),
        robot.action_upper_limits(),
        dt=CONTROL_PERIOD_S,
        max_velocity=robot.VELOCITY_LIMIT,
        max_acceleration=80.0,
        max_jerk=8000.0,
        constrained=constrained,
        device=device,
    )


class StandController(JointTargetController):
    """Holds the nominal standing pose."""

    def NextAction(self, context: Context, history: np.ndarray) -> np.ndarray:
        return robot.nominal_joint_positions()


class RandomController(JointTargetController):
    """Random joint targets under the MPC's velocity, acceleration and jerk limits.

    Model-based RL needs it for its first episodes. The draw at each step depends only
    on the context's seed and the step index, so a seed gives one episode.
    """

    def __init__(self, *, constrained: bool = True) -> None:
        super().__init__()
        self._sampler = make_action_sampler(constrained=constrained)
        self._generator = torch.Generator()

    def NextAction(self, context: Context, history: np.ndarray) -> np.ndarray:
        self._generator.manual_seed(self.seed(context) * 1_000_003 + self.step_index(context))
        sequences = self._sampler.sample(
            torch.tensor(history, dtype=torch.float32), 1, 1, generator=self._generator
        )
        return sequences[0, 0].double().numpy()
