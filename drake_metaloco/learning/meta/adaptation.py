"""Online meta-adaptation from the last K transitions (paper III-B, Algorithm 4).

Every control step (50 Hz) the adapter scores each training condition's latent C_i with
the meta-trained weights θ* on the recent transitions, picks the most likely condition,
and takes a few optimiser steps on θ and C_i* from (θ*, C_i*) on those transitions. It
restarts from θ* every call, as the paper does, so one bad window cannot drift the model.

The likelihood of condition i is exp(−L_i / temperature) normalised over conditions,
where L_i is the z-scored-delta MSE (mean over rows and state entries). The authors'
code used exp(−sum over state entries / rows), i.e. temperature = 1 / state_dim here; the
argmax, which is what selects the condition, does not depend on the temperature.

Defaults follow the authors' online adaptation (their code's settings): 5 epochs of
Adam at lr 1e-3 with minibatch 32 on K = 5 rows is 5 full-batch Adam steps.

Speed: there is no module copy per call. The working weights and the Adam moments are
allocated once; a call copies θ* into them, and all condition scores come from one
batched forward pass over N·K rows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as functional
from torch import Tensor

from drake_metaloco.learning.meta.inner_optimizer import InnerOptimizer, InnerOptimizerName
from drake_metaloco.learning.models.forward_model import (
    ForwardModel,
    normalized_inputs,
    normalized_mlp,
    with_latent,
)
from drake_metaloco.learning.models.meta_model import MetaModel
from drake_metaloco.learning.settings import check_sizes

ArrayLike = np.ndarray | Tensor


#: The range of each size of `AdaptationConfig`: the meta controllers adapt on windows
#: of 5 to 50 transitions in up to 20 steps, at 50 Hz.
ADAPTATION_SIZES = {"window": (1, 10_000), "score_window": (1, 10_000), "inner_steps": (0, 1000)}


@dataclass(frozen=True)
class AdaptationConfig:
    """Settings of Algorithm 4.

    ``window`` is K, the number of most recent transitions used; ``inner_steps`` the
    optimiser steps per call. ``adapt_weights`` / ``adapt_latent`` choose what is
    optimised (latent only is cheaper and cannot overfit the weights to 5 rows).
    ``latent_learning_rate`` None means ``learning_rate``. ``default_condition`` is the
    condition returned before any transition is seen.
    """

    window: int = 5
    inner_steps: int = 5
    learning_rate: float = 1e-3
    latent_learning_rate: float | None = None
    optimizer: InnerOptimizerName = "adam"
    adapt_weights: bool = True
    adapt_latent: bool = True
    temperature: float = 1.0
    default_condition: int = 0
    #: Transitions the conditions are scored on (None: ``window``). Longer than K, the
    #: choice flickers less between conditions that fit a few steps alike, at the cost of
    #: switching later after a change; the inner steps still use the last K.
    score_window: int | None = None
    #: None: each step's likelihoods from its window alone (the paper). A probability:
    #: the conditions are filtered over time as a hidden Markov chain that switches with
    #: this probability per step: the belief carries over, each window's likelihoods
    #: update it, so a condition must explain several windows better before it is chosen
    #: (steady on four legs) while a large, persistent error (a leg lost) still switches
    #: within a few steps.
    switch_probability: float | None = None
    #: False: always plan with ``default_condition`` (its latent, its normalisation); with
    #: ``inner_steps`` 0 too, online adaptation is off: θ* as meta-trained.
    choose_condition: bool = True

    def __post_init__(self) -> None:
        check_sizes(self, ADAPTATION_SIZES, "adaptation")  # before a window is kept
        if self.window < 1 or self.inner_steps < 0:
            raise ValueError(f"window must be positive and inner_steps >= 0 in {self}")
        if self.switch_probability is not None and not 0.0 < self.switch_probability <= 1.0:
            raise ValueError(f"switch_probability must be in (0, 1], got {self.switch_probability}")
        if self.score_window is not None and self.score_window < 1:
            raise ValueError(f"score_window must be positive (or None), got {self.score_window}")
        if self.learning_rate <= 0.0 or (
            self.latent_learning_rate is not None and self.latent_learning_rate <= 0.0
        ):
            raise ValueError("learning rates must be positive")
        if self.optimizer not in ("adam", "sgd"):
            raise ValueError(f"optimizer must be 'adam' or 'sgd', got {self.optimizer}")
        if self.temperature <= 0.0:
            raise ValueError(f"temperature must be positive, got {self.temperature}")


@dataclass
class AdaptationResult:
    """What one adaptation call found.

    ``parameters`` maps ``ForwardModel.named_parameters()`` names to the adapted weights
    (θ* itself when the weights are not adapted or there was no data: do not modify
    them in place); ``latent`` is the adapted C_i*; ``losses`` (N,) are the conditions'
    losses under θ* (nan without data); ``adapted_loss`` is the loss of the adapted
    (weights, latent) on the window; ``transitions`` the rows used.
    """

    condition_index: int
    condition_name: str
    likelihoods: Tensor
    losses: Tensor
    parameters: dict[str, Tensor]
    latent: Tensor
    adapted_loss: float
    transitions: int
    #: The condition's Δs normalisation (mean, std) for a meta model with condition
    #: outputs (``MetaModel.delta_normalization``); None: the shared one of θ*.
    delta_normalization: tuple[Tensor, Tensor] | None = None


def load_parameters_into(
    model: ForwardModel,
    parameters: Mapping[str, Tensor],
    delta_normalization: tuple[Tensor, Tensor] | None = None,
) -> ForwardModel:
    """Copy adapted weights into ``model`` (a working copy the planner uses), in place.

    The input normalisation is θ*'s, shared by adapted models; ``delta_normalization``
    (a condition's own, see ``AdaptationResult``) replaces the Δs one when given.
    Raises ``KeyError`` for a missing weight. Returns ``model``.
    """
    with torch.no_grad():
        for name, parameter in model.named_parameters():
            parameter.copy_(parameters[name])
        if delta_normalization is not None:
            model.delta_mean.copy_(delta_normalization[0])
            model.delta_std.copy_(delta_normalization[1])
    return model


def working_copy(meta_model: MetaModel) -> ForwardModel:
    """A separate ``ForwardModel`` equal to θ* (built once; refill it each step with
    ``load_parameters_into``)."""
    model = ForwardModel(meta_model.model.config)
    model.load_state_dict(meta_model.model.state_dict())
    return model.to(meta_model.model.device).eval()


class MetaAdapter:
    """Algorithm 4 on plain tensors: condition scores, likelihoods, inner steps from θ*.

    Not thread-safe: the working buffers are reused by every call.
    """

    def __init__(self, meta_model: MetaModel, config: AdaptationConfig | None = None) -> None:
        self.meta_model = meta_model
        self.config = config or AdaptationConfig()
        if not 0 <= self.config.default_condition < meta_model.num_conditions:
            raise ValueError(
                f"default_condition {self.config.default_condition} is not one of the "
                f"{meta_model.num_conditions} conditions"
            )
        model = meta_model.model
        self._model = model
        self._device = model.device
        self._names = [name for name, _ in model.named_parameters()]
        self._meta_weights = [parameter.detach() for parameter in model.parameters()]
        self._latents = meta_model.latents.detach().to(self._device, torch.float32)
        self._output_shift = meta_model.output_shift
        self._output_scale = meta_model.output_scale
        # Each condition's Δs normalisation for the planner, worked out once, not per step;
        # None: the shared one.
        self._delta_normalizations = [
            meta_model.delta_normalization(i) if meta_model.has_condition_outputs else None
            for i in range(meta_model.num_conditions)
        ]
        self._working = [weight.clone().requires_grad_(True) for weight in self._meta_weights]
        self._latent = torch.zeros(model.config.latent_dim, device=self._device)
        self._latent.requires_grad_(True)
        latent_rate = self.config.latent_learning_rate or self.config.learning_rate
        groups = []
        if self.config.adapt_weights:
            groups.append((self._working, self.config.learning_rate))
        if self.config.adapt_latent:
            groups.append(([self._latent], latent_rate))
        self._optimizer = InnerOptimizer(self.config.optimizer, groups)

    @property
    def num_conditions(self) -> int:
        """N, the number of training conditions."""
        return self.meta_model.num_conditions

    def condition_losses(
        self, states: ArrayLike, actions: ArrayLike, next_states: ArrayLike
    ) -> Tensor:
        """(N,) z-scored-delta MSE of (θ*, C_i) on the transitions, for every condition."""
        inputs, targets = self._window(states, actions, next_states)
        if inputs.shape[0] == 0:
            return torch.full((self.num_conditions,), math.nan, device=self._device)
        return self._condition_losses(inputs, targets)

    def likelihoods(self, losses: Tensor) -> Tensor:
        """(N,) probabilities softmax(−losses / temperature); uniform where all are nan."""
        if bool(torch.isnan(losses).all()):
            return torch.full_like(losses, 1.0 / losses.shape[0])
        scores = -torch.nan_to_num(losses, nan=math.inf) / self.config.temperature
        return torch.softmax(scores, dim=0)

    def filtered(self, likelihoods: Tensor, belief: Tensor | None) -> Tensor:
        """The belief after this step: the previous one spread by the switch probability,
        times this window's likelihoods, normalised. Without a filter: the likelihoods."""
        probability = self.config.switch_probability
        if probability is None or belief is None:
            return likelihoods
        belief = belief.to(likelihoods.device)
        predicted = (1.0 - probability) * belief + probability / belief.shape[0]
        posterior = predicted * likelihoods
        total = posterior.sum()
        return posterior / total if bool(total > 0) else likelihoods

    def adapt(
        self,
        states: ArrayLike,
        actions: ArrayLike,
        next_states: ArrayLike,
        belief: Tensor | None = None,
    ) -> AdaptationResult:
        """Pick the most likely condition and adapt (θ*, C_i*) to the last K transitions.

        Inputs are (T, state_dim), (T, action_dim), (T, state_dim); only the last
        ``window`` rows are used. With no rows, θ*, uniform likelihoods and the default
        condition's latent come back. ``belief``: the previous step's likelihoods, for the
        filter of ``switch_probability``.
        """
        score_inputs, score_targets = self._window(
            states, actions, next_states, self.config.score_window or self.config.window
        )
        inputs, targets = score_inputs[-self.config.window :], score_targets[-self.config.window :]
        rows = int(inputs.shape[0])
        if rows == 0:
            index = self.config.default_condition
            losses = torch.full((self.num_conditions,), math.nan, device=self._device)
            return AdaptationResult(
                condition_index=index,
                condition_name=self.meta_model.condition_names[index],
                likelihoods=self.likelihoods(losses),
                losses=losses,
                parameters=dict(zip(self._names, self._meta_weights, strict=True)),
                latent=self._latents[index].clone(),
                adapted_loss=math.nan,
                transitions=0,
                delta_normalization=self._delta_normalizations[index],
            )
        losses = self._condition_losses(score_inputs, score_targets)
        likelihoods = self.filtered(self.likelihoods(losses), belief)
        index = (
            int(torch.argmax(likelihoods))
            if self.config.choose_condition
            else self.config.default_condition
        )
        weights, latent, adapted_loss = self._inner_loop(inputs, targets, index)
        return AdaptationResult(
            condition_index=index,
            condition_name=self.meta_model.condition_names[index],
            likelihoods=likelihoods,
            losses=losses,
            parameters=dict(zip(self._names, weights, strict=True)),
            latent=latent,
            adapted_loss=adapted_loss,
            transitions=rows,
            delta_normalization=self._delta_normalizations[index],
        )

    @property
    def memory(self) -> int:
        """How many past transitions a caller must keep: the longer of the two windows."""
        return max(self.config.window, self.config.score_window or 0)

    def _window(
        self,
        states: ArrayLike,
        actions: ArrayLike,
        next_states: ArrayLike,
        rows: int | None = None,
    ) -> tuple[Tensor, Tensor]:
        """The last `rows` (default K) rows, z-scored: network inputs and targets."""
        config = self._model.config
        tensors = []
        for value, width, name in (
            (states, config.state_dim, "states"),
            (actions, config.action_dim, "actions"),
            (next_states, config.state_dim, "next_states"),
        ):
            tensor = torch.as_tensor(value, dtype=torch.float32, device=self._device)
            if tensor.dim() == 1 and tensor.shape[0] == 0:
                tensor = tensor.reshape(0, width)
            if tensor.dim() != 2 or tensor.shape[1] != width:
                raise ValueError(f"{name} must have shape (T, {width}), got {tuple(tensor.shape)}")
            tensors.append(tensor[-(rows or self.config.window) :])
        states_t, actions_t, next_t = tensors
        if not states_t.shape[0] == actions_t.shape[0] == next_t.shape[0]:
            raise ValueError(
                "states, actions and next_states need the same number of rows; got "
                f"{states_t.shape[0]}, {actions_t.shape[0]}, {next_t.shape[0]}"
            )
        with torch.no_grad():
            inputs = normalized_inputs(self._model, states_t, actions_t)
            targets = self._model.normalized_delta_target(states_t, next_t)
        return inputs, targets

    def _condition_losses(self, inputs: Tensor, targets: Tensor) -> Tensor:
        """One forward pass over N·K rows: every latent against every transition."""
        count, rows = self.num_conditions, inputs.shape[0]
        with torch.no_grad():
            batched = torch.cat(
                (
                    inputs.expand(count, rows, inputs.shape[1]),
                    self._latents[:, None, :].expand(count, rows, self._latents.shape[1]),
                ),
                dim=-1,
            )
            prediction = normalized_mlp(self._meta_weights, batched)
            if self._output_shift is not None and self._output_scale is not None:
                # Each condition's output in the shared units the targets are in.
                prediction = self._output_shift[:, None] + self._output_scale[:, None] * prediction
            return (prediction - targets).square().mean(dim=(1, 2))

    def _inner_loop(
        self, inputs: Tensor, targets: Tensor, index: int
    ) -> tuple[list[Tensor], Tensor, float]:
        """``inner_steps`` optimiser steps from (θ*, C_index) on the window."""
        config = self.config
        if self._output_shift is not None and self._output_scale is not None:
            targets = (targets - self._output_shift[index]) / self._output_scale[index]
        weights: list[Tensor] = self._working if config.adapt_weights else self._meta_weights
        with torch.no_grad():
            if config.adapt_weights:
                torch._foreach_copy_(self._working, self._meta_weights)
            self._latent.copy_(self._latents[index])
        self._optimizer.reset()
        trainable = self._optimizer.parameters
        if trainable:
            for _ in range(config.inner_steps):
                prediction = normalized_mlp(weights, with_latent(inputs, self._latent))
                loss = functional.mse_loss(prediction, targets)
                self._optimizer.step(torch.autograd.grad(loss, trainable))
        with torch.no_grad():
            prediction = normalized_mlp(weights, with_latent(inputs, self._latent))
            adapted_loss = float(functional.mse_loss(prediction, targets))
            latent = self._latent.detach().clone()
            if config.adapt_weights:
                weights = [weight.detach().clone() for weight in weights]
        return weights, latent, adapted_loss
