"""Sampling-based MPC: choose the next action by rolling candidate sequences through the model.

Optimising is separate from acting (as in mbrl-lib): ``rollout_returns`` evaluates a batch
of action sequences with the learned model and the reward, and each ``Planner`` turns a
state and the last three actions into the next action by optimising over sequences with
it. The planners are:

- ``RandomShootingPlanner``: the paper's Algorithm 2 - sample N smooth sequences, return
  the first action of the best;
- ``CrossEntropyPlanner``: CEM - refit a Gaussian to the elite sequences a few times,
  warm-started from the previous step's plan; what walked best in the prototype
  (4 x 250, 10 % elites, std floor 0.05);
- ``MPPIPlanner``: a softmax-of-returns weighted mean, also warm-started;
- ``ICEMPlanner``: iCEM - CEM with coloured noise, a decaying population and elites
  carried over, for the same walking at a fraction of CEM's model rows.

Every candidate obeys the action box and smoothness limits (``ConstrainedActionSampler``),
so the chosen action does too. ``model_evaluations_per_step`` lets planners be compared at
an equal budget of model rows per control step. All work runs under
``torch.inference_mode()`` on the sampler's device (CPU or CUDA), one batched model call per
horizon step.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, Protocol

import torch
from torch import Tensor

from drake_metaloco.learning.planning.sampling import HISTORY_LENGTH, ConstrainedActionSampler


class DynamicsModel(Protocol):
    """Anything that maps batched (state, action[, latent]) to the next state."""

    def __call__(self, state: Tensor, action: Tensor, latent: Tensor | None = None) -> Tensor: ...


class StepReward(Protocol):
    """A per-step reward on batched states, plus a fall test (e.g. ``WalkingReward``)."""

    def __call__(self, states: Tensor, commanded_velocity: float | Tensor) -> Tensor: ...

    def fallen(self, states: Tensor) -> Tensor: ...


def rollout_returns(
    model: DynamicsModel | Callable[..., Tensor],
    reward: StepReward,
    state: Tensor,
    sequences: Tensor,
    commanded_velocity: float | Tensor,
    discount: float = 1.0,
    *,
    stop_at_predicted_fall: bool = True,
    latent: Tensor | None = None,
) -> Tensor:
    """Discounted predicted return of each action sequence from ``state``.

    ``state`` is (S,) or (N, S); ``sequences`` (N, H, A); ``commanded_velocity`` a float or
    a tensor of shape () or (N,). All N roll-outs advance through
    the model in one batch per step; step h's reward r(s_{h+1}) is weighted by
    discount**h. With ``stop_at_predicted_fall`` a roll-out earns nothing from the first
    predicted state where the reward's fall test is true on: a model that predicts a fall
    should not be credited for the upright-looking states it may predict afterwards.

    A model with a ``folded()`` method (``ForwardModel``) is folded once per call, and the
    reward is computed once on all predicted states, to keep small per-step operations few.
    """
    num_sequences, horizon, _ = sequences.shape
    states = state.expand(num_sequences, state.shape[-1]) if state.dim() == 1 else state
    folded = getattr(model, "folded", None)
    dynamics = folded() if callable(folded) else model
    predicted = []
    for step in range(horizon):
        actions = sequences[:, step]
        states = dynamics(states, actions) if latent is None else dynamics(states, actions, latent)
        predicted.append(states)
    predicted_states = torch.stack(predicted)  # (H, N, S)
    if isinstance(commanded_velocity, Tensor) and commanded_velocity.dim() > 0:
        commanded_velocity = commanded_velocity.expand(num_sequences)
    if stop_at_predicted_fall:
        fused = getattr(reward, "reward_and_upright", None)
        if callable(fused):
            rewards, upright = fused(predicted_states, commanded_velocity)
        else:
            rewards = reward(predicted_states, commanded_velocity)
            upright = ~reward.fallen(predicted_states)
        rewards = rewards * upright.to(rewards.dtype).cumprod_(dim=0)
    else:
        rewards = reward(predicted_states, commanded_velocity)
    if discount == 1.0:
        return rewards.sum(dim=0)
    weights = discount ** torch.arange(horizon, dtype=rewards.dtype, device=rewards.device)
    return weights @ rewards


class Planner(ABC):
    """Chooses the next action from the current state and the last three actions.

    A planner has a ``device`` and an action ``sampler``; ``plan`` checks its inputs and
    calls ``_plan``, which each planner implements.
    """

    device: torch.device
    sampler: ConstrainedActionSampler

    #: Model rows evaluated per call of ``plan`` (the budget planners are compared at).
    model_evaluations_per_step: int
    #: The options that set ``model_evaluations_per_step``: at their defaults, the budget
    #: a planner trains and plans with unless told otherwise (``options.planner_budget``);
    #: 10 000 rows per step for random shooting, CEM and MPPI, equal for comparison.
    budget_options: tuple[str, ...] = ()
    #: The model's predicted return of the sequence the last action came from.
    last_predicted_return: float = math.nan

    def plan(
        self,
        state: Tensor,
        history: Tensor,
        commanded_velocity: float,
        *,
        latent: Tensor | None = None,
    ) -> Tensor:
        """The next action (A,), given the state (S,) and the last actions (3, A), oldest
        first. ``latent`` is passed on to a model that takes a condition vector."""
        with torch.inference_mode():
            state, history = self._inputs(state, history)
            return self._plan(state, history, commanded_velocity, latent)

    @abstractmethod
    def _plan(
        self, state: Tensor, history: Tensor, commanded_velocity: float, latent: Tensor | None
    ) -> Tensor:
        """The next action from checked inputs, under ``torch.inference_mode()``."""

    def _inputs(self, state: Tensor, history: Tensor) -> tuple[Tensor, Tensor]:
        state = torch.as_tensor(state, dtype=torch.float32, device=self.device)
        history = torch.as_tensor(history, dtype=torch.float32, device=self.device)
        if state.dim() != 1:
            raise ValueError(f"state must have shape (state_dim,), got {tuple(state.shape)}")
        if history.shape != (HISTORY_LENGTH, self.sampler.action_dim):
            raise ValueError(
                f"history must have shape ({HISTORY_LENGTH}, {self.sampler.action_dim}), got "
                f"{tuple(history.shape)}"
            )
        return state, history

    @abstractmethod
    def reset(self, seed: int | None = None) -> None:
        """Forget any warm start (start of an episode); reseed when ``seed`` is given."""

    @property
    def warm_start(self) -> Tensor | None:
        """What the planner carries from one step to the next (None: nothing).

        Exposed so that a caller that owns the state (a Drake Context) can keep it."""
        return None

    @warm_start.setter
    def warm_start(self, value: Tensor | None) -> None:
        if value is not None:
            raise ValueError(f"{type(self).__name__} keeps no warm start")


class _SamplingPlanner(Planner):
    """What the planners share: model, reward, sampler, device, generator, roll-outs.

    Every planner takes ``model``, ``reward`` and ``sampler`` (positional, ``*planning``
    in the subclasses), its own options, and these keywords (``**common``): ``horizon``
    (steps, 10), ``discount`` (per step, 1), ``stop_at_predicted_fall`` (a predicted fall
    ends a sequence's return), ``device`` (default: the sampler's), ``generator``
    (default: a new one seeded with ``seed``).
    """

    def __init__(
        self,
        model: DynamicsModel | Callable[..., Tensor],
        reward: StepReward,
        sampler: ConstrainedActionSampler,
        *,
        horizon: int = 10,
        discount: float = 1.0,
        stop_at_predicted_fall: bool = True,
        device: str | torch.device | None = None,
        generator: torch.Generator | None = None,
        seed: int = 0,
    ) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be at least 1, got {horizon}")
        if not 0.0 < discount <= 1.0:
            raise ValueError(f"discount must be in (0, 1], got {discount}")
        self.device = torch.device(device) if device is not None else sampler.device
        if sampler.device != self.device:
            sampler = sampler.to(self.device)
        parameters = getattr(model, "parameters", None)
        if callable(parameters):
            first = next(iter(parameters()), None)
            if first is not None and first.device.type != self.device.type:
                raise ValueError(
                    f"the model is on {first.device} but the planner runs on {self.device}; "
                    "move it with model.to(device)"
                )
        self.model = model
        self.reward = reward
        self.sampler = sampler
        self.horizon = int(horizon)
        self.discount = float(discount)
        self.stop_at_predicted_fall = stop_at_predicted_fall
        if generator is not None and generator.device.type != self.device.type:
            raise ValueError(
                f"the generator is on {generator.device}, the planner on {self.device}"
            )
        self.generator = generator or torch.Generator(device=self.device)
        if generator is None:
            self.generator.manual_seed(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.generator.manual_seed(seed)

    def _returns(
        self, state: Tensor, sequences: Tensor, commanded_velocity: float, latent: Tensor | None
    ) -> Tensor:
        return rollout_returns(
            self.model,
            self.reward,
            state,
            sequences,
            commanded_velocity,
            self.discount,
            stop_at_predicted_fall=self.stop_at_predicted_fall,
            latent=latent,
        )


class RandomShootingPlanner(_SamplingPlanner):
    """The paper's Algorithm 2: best of ``num_sequences`` smooth random sequences."""

    budget_options = ("num_sequences", "horizon")

    def __init__(
        self,
        *planning: Any,
        num_sequences: int = 1000,
        **common: Any,
    ) -> None:
        super().__init__(*planning, **common)
        if num_sequences < 1:
            raise ValueError(f"num_sequences must be at least 1, got {num_sequences}")
        self.num_sequences = int(num_sequences)
        self.model_evaluations_per_step = self.num_sequences * self.horizon

    def _plan(
        self, state: Tensor, history: Tensor, commanded_velocity: float, latent: Tensor | None
    ) -> Tensor:
        sequences = self.sampler.sample(history, self.num_sequences, self.horizon, self.generator)
        returns = self._returns(state, sequences, commanded_velocity, latent)
        best = int(torch.argmax(returns))
        self.last_predicted_return = float(returns[best])
        return sequences[best, 0].clone()


class WarmStartedPlanner(_SamplingPlanner):
    """A planner that keeps a mean sequence between steps, shifted by one step."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._previous_mean: Tensor | None = None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._previous_mean = None

    @property
    def warm_start(self) -> Tensor | None:
        return self._previous_mean

    @warm_start.setter
    def warm_start(self, value: Tensor | None) -> None:
        self._previous_mean = value

    def _initial_mean(self, history: Tensor) -> Tensor:
        """Last step's mean shifted by one (its last step repeated), else hold still."""
        previous = self._previous_mean
        if previous is None:
            return history[-1].expand(self.horizon, -1).clone()
        previous = torch.as_tensor(previous, dtype=torch.float32, device=self.device)
        if previous.shape != (self.horizon, self.sampler.action_dim):
            raise ValueError(
                f"warm_start must have shape ({self.horizon}, {self.sampler.action_dim}), got "
                f"{tuple(previous.shape)}"
            )
        return torch.cat((previous[1:], previous[-1:]))

    def _initial_std(self, initial_std: float | Tensor | None) -> Tensor:
        """(H, A) std each step starts from: `initial_std`, default a quarter of the box
        width, at least the planner's `std_floor`."""
        if initial_std is None:
            initial = (self.sampler.upper - self.sampler.lower) / 4.0
        else:
            initial = torch.as_tensor(initial_std, dtype=torch.float32, device=self.device)
        initial = initial.expand(self.sampler.action_dim).clamp(min=self.std_floor)
        return initial.expand(self.horizon, -1).contiguous()

    def _first_action_in_bounds(self, action: Tensor, history: Tensor) -> Tensor:
        """Clip a mean's first action into the first step's interval (convexity keeps it
        there up to rounding)."""
        low, high = self.sampler.feasible_interval(history)
        return torch.clamp(action, low, high)

    def _noisy_sequences(self, mean: Tensor, std: Tensor, count: int, history: Tensor) -> Tensor:
        """``count`` Gaussian sequences around ``mean``, projected onto the constraints."""
        noise = torch.randn(
            (self.horizon, count, self.sampler.action_dim),
            generator=self.generator,
            device=self.device,
        )
        # Step-major (H, N, A) storage: each step of the projection reads a contiguous slice.
        raw = torch.addcmul(mean.unsqueeze(1), noise, std.unsqueeze(1)).transpose(0, 1)
        return self.sampler.project(raw, history)


class CrossEntropyPlanner(WarmStartedPlanner):
    """Cross-entropy method over action sequences.

    Each of ``iterations`` rounds draws ``population`` Gaussian sequences around the mean,
    projects them onto the constraints, and refits mean and per-step std to the best
    ``elite_fraction`` (std at least ``std_floor``, rad). The mean starts from the previous
    step's final mean shifted by one step; the std restarts at ``initial_std`` each step
    (default: a quarter of the box width, at least ``std_floor``). Returns the first action
    of the best sequence seen, or of the final elite mean with ``return_mean_elites``.
    """

    budget_options = ("population", "iterations", "horizon")

    def __init__(
        self,
        *planning: Any,
        population: int = 250,
        iterations: int = 4,
        elite_fraction: float = 0.1,
        std_floor: float = 0.05,
        initial_std: float | Tensor | None = None,
        momentum: float = 0.0,
        return_mean_elites: bool = False,
        **common: Any,
    ) -> None:
        super().__init__(*planning, **common)
        if population < 2 or iterations < 1:
            raise ValueError("need population >= 2 and iterations >= 1")
        if not 0.0 < elite_fraction <= 1.0:
            raise ValueError(f"elite_fraction must be in (0, 1], got {elite_fraction}")
        if not 0.0 <= momentum < 1.0:
            raise ValueError(f"momentum must be in [0, 1), got {momentum}")
        self.population = int(population)
        self.iterations = int(iterations)
        self.num_elites = max(2, round(elite_fraction * self.population))
        self.std_floor = float(std_floor)
        self.momentum = float(momentum)
        self.return_mean_elites = return_mean_elites
        self.initial_std = self._initial_std(initial_std)
        self.model_evaluations_per_step = self.iterations * self.population * self.horizon

    def _plan(
        self, state: Tensor, history: Tensor, commanded_velocity: float, latent: Tensor | None
    ) -> Tensor:
        mean = self._initial_mean(history)
        std = self.initial_std
        best_return = -math.inf
        best_action = mean[0]
        for _ in range(self.iterations):
            sequences = self._noisy_sequences(mean, std, self.population, history)
            returns = self._returns(state, sequences, commanded_velocity, latent)
            elite_returns, elite_rows = torch.topk(returns, self.num_elites, sorted=True)
            if float(elite_returns[0]) > best_return:
                best_return = float(elite_returns[0])
                best_action = sequences[elite_rows[0], 0]
            elites = sequences[elite_rows]
            new_mean = elites.mean(dim=0)
            mean = new_mean if self.momentum == 0.0 else torch.lerp(new_mean, mean, self.momentum)
            std = elites.std(dim=0, correction=0).clamp_(min=self.std_floor)
        self._previous_mean = mean
        self.last_predicted_return = best_return
        if self.return_mean_elites:
            return self._first_action_in_bounds(mean[0], history)
        return best_action.clone()


class MPPIPlanner(WarmStartedPlanner):
    """Model-predictive path integral control: a return-weighted mean of noisy sequences.

    Each of ``iterations`` rounds draws ``num_sequences`` sequences around the mean with
    std ``noise_std`` (rad), projects them, and replaces the mean by the average weighted
    by softmax(return / temperature). Returns the mean's first action; warm-started like
    CEM. ``last_predicted_return`` is the best sampled sequence's return.
    """

    budget_options = ("num_sequences", "horizon", "iterations")

    def __init__(
        self,
        *planning: Any,
        num_sequences: int = 1000,
        iterations: int = 1,
        temperature: float = 0.5,
        noise_std: float | Tensor = 0.05,
        **common: Any,
    ) -> None:
        super().__init__(*planning, **common)
        if num_sequences < 1 or iterations < 1 or temperature <= 0.0:
            raise ValueError("need num_sequences >= 1, iterations >= 1 and temperature > 0")
        self.num_sequences = int(num_sequences)
        self.iterations = int(iterations)
        self.temperature = float(temperature)
        std = torch.as_tensor(noise_std, dtype=torch.float32, device=self.device)
        self.noise_std = std.expand(self.horizon, self.sampler.action_dim).contiguous()
        self.model_evaluations_per_step = self.iterations * self.num_sequences * self.horizon

    def _plan(
        self, state: Tensor, history: Tensor, commanded_velocity: float, latent: Tensor | None
    ) -> Tensor:
        mean = self._initial_mean(history)
        for _ in range(self.iterations):
            sequences = self._noisy_sequences(mean, self.noise_std, self.num_sequences, history)
            returns = self._returns(state, sequences, commanded_velocity, latent)
            weights = torch.softmax(returns / self.temperature, dim=0)
            mean = torch.einsum("n,nha->ha", weights, sequences)
            self.last_predicted_return = float(returns.max())
        self._previous_mean = mean
        return self._first_action_in_bounds(mean[0], history)
