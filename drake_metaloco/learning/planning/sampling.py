"""Smooth, bounded action sequences for sampling-based MPC (the paper's section III-A2).

An action is the vector of desired joint positions (rad, absolute). Each step of a sequence
is drawn from the previous three actions so that the finite-difference velocity,
acceleration and jerk of the desired positions stay within their limits:

    v_t = (a_t - a_{t-1}) / dt,  acc_t = (v_t - v_{t-1}) / dt,  jerk_t = (acc_t - acc_{t-1}) / dt.

Given the history, each limit is an interval on a_t; so is the hard joint box. A plain
intersection can still run into a wall it cannot stop for in time (the acceleration limit
caps how fast the velocity can shrink), so one more interval is added: the
*braking bound*. Writing d = a_t - a_{t-1} for the step's displacement and
delta = max_acceleration * dt**2 for the largest change of displacement per step, the
fastest stop moves on by d - delta, d - 2*delta, ... while these are positive, so a_t
must satisfy

    a_t + sum_{k >= 1} max(d - k*delta, 0) <= upper   (and the mirror image at lower).

The left side is convex, piecewise linear and increasing in a_t, so the bound is an
upper limit on a_t with a closed form (see ``_braking_interval``). With it,
a history that is itself within the limits and can still stop ("viable") always leaves a
non-empty interval, for every later step too, provided max_jerk * dt >= 2 *
max_acceleration: then the jerk limit can never stop the acceleration from jumping to
-max_acceleration, and braking is always possible. The paper's limits (8 rad/s, 80 rad/s²,
8000 rad/s³ at dt = 0.02 s) meet this exactly (jerk_max * dt = 160 = 2 * 80), so the jerk
limit never binds for them, and after the first step (which checks the history's own
acceleration) its interval is not computed. With a smaller jerk limit it is computed at
every step, and the interval can become empty.

When the interval is empty anyway (an infeasible history, e.g. from a user or after a
reset), the constraints are applied in order of priority - box, velocity, acceleration,
jerk, braking - and a constraint that would empty the interval is replaced by the point of
the interval nearest to it. The box therefore always wins.

``constrained=False`` is the paper's ablation: uniform in the box, projection = clipping
into the box.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
import torch
from torch import Tensor

from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S

ArrayLike = float | Sequence[float] | np.ndarray | Tensor

#: Actions a sample is drawn from: the last three give its velocity, acceleration and jerk.
HISTORY_LENGTH = 3


class ConstrainedActionSampler:
    """Samples and projects action sequences that obey the joint box and smoothness limits.

    Everything is vectorised over the batch of sequences; only the horizon is a Python
    loop, because each step's interval depends on the previous steps.
    """

    def __init__(
        self,
        lower: ArrayLike,
        upper: ArrayLike,
        *,
        dt: float = CONTROL_PERIOD_S,
        max_velocity: ArrayLike = 8.0,
        max_acceleration: ArrayLike = 80.0,
        max_jerk: ArrayLike = 8000.0,
        constrained: bool = True,
        device: str | torch.device = "cpu",
    ) -> None:
        self.device = torch.device(device)
        self.dt = float(dt)
        self.constrained = bool(constrained)
        self.lower = _vector(lower, None, "lower", self.device)
        self.action_dim = int(self.lower.shape[0])
        self.upper = _vector(upper, self.action_dim, "upper", self.device)
        self.max_velocity = _vector(max_velocity, self.action_dim, "max_velocity", self.device)
        self.max_acceleration = _vector(
            max_acceleration, self.action_dim, "max_acceleration", self.device
        )
        self.max_jerk = _vector(max_jerk, self.action_dim, "max_jerk", self.device)
        if self.dt <= 0.0:
            raise ValueError(f"dt must be positive, got {dt}")
        if bool((self.lower > self.upper).any()):
            raise ValueError("lower must be <= upper in every dimension")
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            if not bool((getattr(self, name) > 0.0).all()):
                raise ValueError(f"{name} must be positive in every dimension")
        self._jerk_can_bind = bool(
            (self.max_jerk * self.dt < 2.0 * self.max_acceleration * (1.0 - 1e-6)).any()
        )
        self._constants = _Constants.build(
            lower=self.lower,
            upper=self.upper,
            velocity_step=self.max_velocity * self.dt,
            acceleration_step=self.max_acceleration * self.dt**2,
            jerk_step=self.max_jerk * self.dt**3,
        )
        self._batch_constants: dict[int, _Constants] = {}
        self._box_width = self.upper - self.lower

    @property
    def jerk_can_bind(self) -> bool:
        """True when max_jerk * dt < 2 * max_acceleration: then feasibility is not guaranteed."""
        return self._jerk_can_bind

    def to(self, device: str | torch.device) -> ConstrainedActionSampler:
        """A copy of this sampler whose constants live on ``device``."""
        return ConstrainedActionSampler(
            self.lower.cpu(),
            self.upper.cpu(),
            dt=self.dt,
            max_velocity=self.max_velocity.cpu(),
            max_acceleration=self.max_acceleration.cpu(),
            max_jerk=self.max_jerk.cpu(),
            constrained=self.constrained,
            device=device,
        )

    def hold_history(self, action: ArrayLike) -> Tensor:
        """A (3, action_dim) history of standing still at ``action`` (clipped into the box)."""
        position = _vector(action, self.action_dim, "action", self.device)
        position = torch.minimum(torch.maximum(position, self.lower), self.upper)
        return position.expand(HISTORY_LENGTH, self.action_dim).clone()

    def feasible_interval(self, history: Tensor) -> tuple[Tensor, Tensor]:
        """Bounds (low, high) on the next action given the last three, oldest first.

        ``history`` has shape (batch, 3, action_dim) or (3, action_dim); the bounds have
        shape (batch, action_dim) or (action_dim,).
        """
        history = self._check_history(history)
        if not self.constrained:
            shape = history.shape[:-2] + (self.action_dim,)
            return self.lower.expand(shape).clone(), self.upper.expand(shape).clone()
        position, displacement, displacement_change = _history_differences(history)
        constants = self._constants_for(history.shape[0]) if history.dim() == 3 else self._constants
        interval = self._interval(position, displacement, displacement_change, constants)
        # Back to absolute positions; clip away the rounding of (upper - p) + p.
        interval = torch.clamp(interval.add_(position), self.lower, self.upper)
        return interval[0], interval[1]

    def sample(
        self,
        history: Tensor,
        num_sequences: int,
        horizon: int,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Sequences (num_sequences, horizon, action_dim), each step uniform in its interval.

        ``history`` is (3, action_dim), shared by all sequences, or one per sequence
        (num_sequences, 3, action_dim).
        """
        # Step-major (H, N, A) storage keeps each step's slice contiguous; callers get a view.
        uniform = torch.rand(
            (horizon, num_sequences, self.action_dim),
            generator=generator,
            device=self.device,
            dtype=torch.float32,
        ).transpose(0, 1)
        if not self.constrained:
            return uniform.mul_(self._box_width).add_(self.lower)
        return self._roll(uniform, history, mode="sample")

    def project(self, raw_sequences: Tensor, history: Tensor) -> Tensor:
        """Clip each step of ``raw_sequences`` (N, H, action_dim) into its feasible interval.

        Step h is clipped given the already projected steps before it, so the result obeys
        every limit; it is a new tensor. Used by CEM and MPPI on their Gaussian samples.
        Raw sequences stored step-major (a transposed (H, N, A) tensor) are read fastest.
        """
        raw_sequences = torch.as_tensor(raw_sequences, dtype=torch.float32, device=self.device)
        if raw_sequences.dim() != 3 or raw_sequences.shape[-1] != self.action_dim:
            raise ValueError(
                f"raw_sequences must have shape (N, H, {self.action_dim}), "
                f"got {tuple(raw_sequences.shape)}"
            )
        if not self.constrained:
            return torch.minimum(torch.maximum(raw_sequences, self.lower), self.upper)
        return self._roll(raw_sequences, history, mode="project")

    def _roll(self, values: Tensor, history: Tensor, *, mode: str) -> Tensor:
        """Walk the horizon: turn ``values`` (uniform numbers or raw actions) into actions."""
        num_sequences, horizon, _ = values.shape
        history = self._check_history(history)
        if history.dim() == 3 and history.shape[0] not in (1, num_sequences):
            raise ValueError(
                f"history batch {history.shape[0]} does not match {num_sequences} sequences"
            )
        position, displacement, displacement_change = _history_differences(history)
        batch_constants = self._constants_for(num_sequences)
        # Step-major storage: each step's slice is contiguous; the result is a (N, H, A) view.
        output = torch.empty(
            (horizon, num_sequences, self.action_dim), dtype=torch.float32, device=self.device
        )
        for step in range(horizon):
            constants = batch_constants if position.dim() == 2 else self._constants
            # After the first step the previous one met the acceleration limit, so a jerk
            # limit of at least 2 * max_acceleration / dt cannot bind (module docstring).
            use_jerk = step == 0 or self._jerk_can_bind
            interval = self._interval(
                position, displacement, displacement_change if use_jerk else None, constants
            )
            low, high = interval[0], interval[1]
            if mode == "sample":
                step_displacement = torch.addcmul(low, values[:, step], high - low)
            else:
                step_displacement = torch.clamp(values[:, step] - position, low, high)
            new_position = torch.add(position, step_displacement, out=output[step])
            if self._jerk_can_bind:
                displacement_change = step_displacement - displacement
            displacement = step_displacement
            position = new_position
        # Rounding can put a step an ulp outside the box; the box is hard, so clip exactly.
        torch.clamp(output, self.lower, self.upper, out=output)
        return output.transpose(0, 1)

    def _interval(
        self,
        position: Tensor,
        displacement: Tensor,
        displacement_change: Tensor | None,
        constants: _Constants,
    ) -> Tensor:
        """Interval (low, high), stacked, on the next displacement a_t - a_{t-1}.

        Constraints are applied in priority order (box, velocity, acceleration, jerk,
        braking), each clamped into the interval so far (see ``_intersect``). The jerk
        constraint is skipped when ``displacement_change`` is None. ``constants`` are the
        limits already expanded to the batch shape, because broadcasting costs time.
        """
        # The box as displacements: (lower - p, upper - p); their sizes are wall distances.
        box = constants.box - position
        interval = _intersect(box, constants.velocity)
        interval = _intersect(interval, displacement + constants.acceleration)
        if displacement_change is not None:
            jerk_centre = displacement + displacement_change
            interval = _intersect(interval, jerk_centre + constants.jerk)
        return _intersect(interval, self._braking_interval(box, constants))

    @staticmethod
    def _braking_interval(box: Tensor, constants: _Constants) -> Tensor:
        """Largest displacements towards each wall that can still stop in time, signed.

        Solves d + sum_{k>=1} max(d - k*delta, 0) <= r for the largest d, r the distance to
        the wall. On the piece where m = floor(d/delta) terms are positive the left side is
        (m+1)*d - delta*m*(m+1)/2; at d = m*delta it equals delta*m*(m+1)/2, so m =
        floor(sqrt(2*r/delta + 1/4) - 1/2) and d = r/(m+1) + delta*m/2. The distances enter
        signed, as ``box`` = (-r_lower, +r_upper); outside the box m = 0 and the bound is
        the box's.
        """
        pieces = torch.addcmul(constants.quarter, box, constants.signed_two_over_acceleration)
        pieces = pieces.clamp_(min=0.25).sqrt_().sub_(constants.half).floor_()
        return torch.addcmul(
            box / (pieces + constants.one), pieces, constants.signed_half_acceleration
        )

    def _constants_for(self, batch_size: int) -> _Constants:
        """The limits expanded to (batch_size, action_dim), cached per batch size."""
        constants = self._batch_constants.get(batch_size)
        if constants is None:
            if len(self._batch_constants) > 8:
                self._batch_constants.clear()
            constants = self._constants.expanded(batch_size)
            self._batch_constants[batch_size] = constants
        return constants

    def _check_history(self, history: Tensor) -> Tensor:
        history = torch.as_tensor(history, dtype=torch.float32, device=self.device)
        if history.dim() not in (2, 3) or history.shape[-2:] != (HISTORY_LENGTH, self.action_dim):
            raise ValueError(
                f"history must have shape ({HISTORY_LENGTH}, {self.action_dim}) or (batch, "
                f"{HISTORY_LENGTH}, {self.action_dim}), oldest first; got {tuple(history.shape)}"
            )
        return history


@dataclass(frozen=True)
class _Constants:
    """Per-step limits stacked as (low side, high side) = shape (2, A), or expanded to
    (2, batch, A) for one batch size."""

    box: Tensor  # (lower, upper)
    velocity: Tensor  # (-v*dt, v*dt)
    acceleration: Tensor  # (-a*dt^2, a*dt^2)
    jerk: Tensor  # (-j*dt^3, j*dt^3)
    quarter: Tensor
    half: Tensor
    one: Tensor
    signed_two_over_acceleration: Tensor  # (-, +) 2 / (a*dt^2)
    signed_half_acceleration: Tensor  # (-, +) a*dt^2 / 2

    @classmethod
    def build(
        cls,
        *,
        lower: Tensor,
        upper: Tensor,
        velocity_step: Tensor,
        acceleration_step: Tensor,
        jerk_step: Tensor,
    ) -> _Constants:
        """Stack the per-step limits for both sides."""
        ones = torch.ones_like(lower)

        def both(low_side: Tensor, high_side: Tensor) -> Tensor:
            return torch.stack((low_side, high_side)).contiguous()

        def symmetric(value: Tensor) -> Tensor:
            return both(-value, value)

        return cls(
            box=both(lower, upper),
            velocity=symmetric(velocity_step),
            acceleration=symmetric(acceleration_step),
            jerk=symmetric(jerk_step),
            quarter=both(ones, ones) * 0.25,
            half=both(ones, ones) * 0.5,
            one=both(ones, ones),
            signed_two_over_acceleration=symmetric(2.0 / acceleration_step),
            signed_half_acceleration=symmetric(0.5 * acceleration_step),
        )

    def expanded(self, batch_size: int) -> _Constants:
        """The same constants with a batch dimension, (2, batch_size, A), contiguous."""
        values = {}
        for item in fields(self):
            tensor = getattr(self, item.name).unsqueeze(1)
            values[item.name] = tensor.expand(-1, batch_size, -1).contiguous()
        return _Constants(**values)


def _history_differences(history: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Last position, last displacement and last change of displacement of a history."""
    oldest, middle, last = history[..., 0, :], history[..., 1, :], history[..., 2, :]
    displacement = last - middle
    return last, displacement, displacement - (middle - oldest)


def _intersect(interval: Tensor, other: Tensor) -> Tensor:
    """Intersection of two intervals stacked as (low, high) along the first dimension.

    Clamping ``other`` into ``interval`` gives the intersection when it exists and the
    point of ``interval`` nearest to ``other`` when it does not, so the interval never
    becomes empty and earlier constraints take priority.
    """
    return torch.clamp(other, interval[0], interval[1])


def _vector(value: ArrayLike, size: int | None, name: str, device: torch.device) -> Tensor:
    """A float32 vector of length ``size`` (a scalar is broadcast) on ``device``."""
    tensor = torch.as_tensor(
        value.detach().cpu() if isinstance(value, Tensor) else np.asarray(value),
        dtype=torch.float32,
    )
    if tensor.dim() == 0:
        if size is None:
            raise ValueError(f"{name} must be a vector of shape (action_dim,)")
        tensor = tensor.expand(size)
    if tensor.dim() != 1 or (size is not None and tensor.shape[0] != size):
        expected = "(action_dim,)" if size is None else f"({size},)"
        raise ValueError(f"{name} must have shape {expected}, got {tuple(tensor.shape)}")
    if not bool(torch.isfinite(tensor).all()):
        raise ValueError(f"{name} must be finite")
    return tensor.to(device).contiguous()
