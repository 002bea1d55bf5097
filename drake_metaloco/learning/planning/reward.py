"""The MPC's per-step walking reward and the fall test, on batches of (predicted) states.

The authors' code rewards each predicted state with

    exp(-(xdot - v_des)^2) + exp(-(z - z_nominal)^2) + exp(-roll^2) + exp(-pitch^2) + exp(-yaw^2)

with all weights 1. Here every term is w * exp(-((x - target) / scale)^2) with its own
weight and scale. The defaults are the authors' except two changes measured on this
project's prototype:

- roll and pitch weigh 3: with weight 1, exp(-pitch^2) barely penalises 0.3 rad and
  random shooting learned to lunge forward and fall;
- the height term has a scale of 3 cm: z is in metres, so exp(-(z - z_nominal)^2) with
  scale 1 is within 1e-3 of 1 for every height the robot can reach and carries no signal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

#: Tilt beyond which the robot counts as fallen (the authors' episode termination).
FALL_TILT = math.pi / 4


@dataclass(frozen=True)
class StateIndices:
    """Where the reward's quantities sit in the state vector (the robot side's layout,
    e.g. ``StateIndices.from_names(OBSERVATION_NAMES)``)."""

    forward_velocity: int
    height: int
    roll: int
    pitch: int
    yaw: int

    @classmethod
    def from_names(cls, names: Sequence[str]) -> StateIndices:
        """The indices of the entries named forward_velocity, height, roll, pitch, yaw."""
        fields = ("forward_velocity", "height", "roll", "pitch", "yaw")
        missing = [name for name in fields if name not in names]
        if missing:
            raise ValueError(f"the state layout has no {', '.join(missing)}")
        return cls(**{name: list(names).index(name) for name in fields})

    def max_index(self) -> int:
        """The largest index used; states need at least ``max_index() + 1`` entries."""
        return max(self.forward_velocity, self.height, self.roll, self.pitch, self.yaw)


def fallen(
    states: Tensor,
    indices: StateIndices,
    max_tilt: float = FALL_TILT,
) -> Tensor:
    """True where |roll| or |pitch| exceeds ``max_tilt``; shape ``states.shape[:-1]``."""
    return (states[..., indices.roll].abs() > max_tilt) | (
        states[..., indices.pitch].abs() > max_tilt
    )


@dataclass(frozen=True)
class WalkingReward:
    """Per-step reward for walking at a commanded forward velocity; call it on states.

    ``reward(states, commanded_velocity)`` takes states of shape (..., state_dim) and a
    commanded forward velocity (m/s) that is a float or a tensor broadcastable to
    ``states.shape[:-1]``; it may change from call to call. Returns shape
    ``states.shape[:-1]``.
    """

    indices: StateIndices
    velocity_weight: float = 1.0
    velocity_scale: float = 1.0
    height_weight: float = 1.0
    height_target: float = 0.1855
    height_scale: float = 0.03
    roll_weight: float = 3.0
    roll_scale: float = 1.0
    pitch_weight: float = 3.0
    pitch_scale: float = 1.0
    yaw_weight: float = 1.0
    yaw_scale: float = 1.0
    fall_tilt: float = FALL_TILT
    _constants: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("velocity_scale", "height_scale", "roll_scale", "pitch_scale", "yaw_scale"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")

    @property
    def max_reward(self) -> float:
        """The reward of a state that meets every target: the sum of the weights."""
        return (
            self.velocity_weight
            + self.height_weight
            + self.roll_weight
            + self.pitch_weight
            + self.yaw_weight
        )

    def __call__(self, states: Tensor, commanded_velocity: float | Tensor) -> Tensor:
        """The reward of each state, shape ``states.shape[:-1]``."""
        return self.reward_and_upright(states, commanded_velocity)[0]

    def reward_and_upright(
        self, states: Tensor, commanded_velocity: float | Tensor
    ) -> tuple[Tensor, Tensor]:
        """The reward and ``~fallen(states)`` together, sharing one gather (for roll-outs)."""
        if states.shape[-1] <= self.indices.max_index():
            raise ValueError(
                f"states have {states.shape[-1]} entries; the indices need "
                f"{self.indices.max_index() + 1}"
            )
        columns, targets, inverse_scales, weights, squared_tilt_limits = self._constants_for(states)
        # Scaled errors of (forward velocity, height, roll, pitch, yaw); the velocity's
        # target is the command.
        errors = torch.index_select(states, -1, columns).sub_(targets)
        errors[..., 0].sub_(commanded_velocity)
        squared = errors.mul_(inverse_scales).square_()
        upright = (squared[..., 2:4] <= squared_tilt_limits).all(dim=-1)
        # exp(-80) ~ 2e-35 is as good as 0 here, and beyond it exp's results turn denormal,
        # which made the reward of a badly predicted batch ~50x slower.
        reward = squared.clamp_(max=80.0).neg_().exp_() @ weights
        return reward, upright

    def fallen(self, states: Tensor) -> Tensor:
        """True where the robot has tipped past ``fall_tilt`` in roll or pitch."""
        return fallen(states, self.indices, self.fall_tilt)

    def _constants_for(self, states: Tensor) -> tuple[Tensor, ...]:
        """Columns, targets, 1/scales, weights and squared scaled tilt limits of the terms,
        on the states' device and dtype, built once."""
        key = (states.device, states.dtype)
        constants = self._constants.get(key)
        if constants is None:
            indices = self.indices
            columns = torch.tensor(
                [
                    indices.forward_velocity,
                    indices.height,
                    indices.roll,
                    indices.pitch,
                    indices.yaw,
                ],
                device=states.device,
            )
            options = {"device": states.device, "dtype": states.dtype}
            targets = torch.tensor([0.0, self.height_target, 0.0, 0.0, 0.0], **options)
            scales = torch.tensor(
                [
                    self.velocity_scale,
                    self.height_scale,
                    self.roll_scale,
                    self.pitch_scale,
                    self.yaw_scale,
                ],
                **options,
            )
            weights = torch.tensor(
                [
                    self.velocity_weight,
                    self.height_weight,
                    self.roll_weight,
                    self.pitch_weight,
                    self.yaw_weight,
                ],
                **options,
            )
            tilt_limits = (self.fall_tilt / scales[2:4]) ** 2
            constants = (columns, targets, 1.0 / scales, weights, tilt_limits)
            self._constants[key] = constants
        return constants
