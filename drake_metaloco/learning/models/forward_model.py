"""The learned forward model s' = s + Δs(s, a[, latent]) and its training (paper III-A1).

A ReLU MLP maps the z-scored state and action (and, for meta-learning, a condition latent
vector) to the z-scored state change. Z-scoring matters here: raw deltas differ by ~1000x
in scale between joint angles and base height, and an unscaled MSE
would ignore the small ones.

The normalisation statistics are buffers saved with the weights and are frozen once
fitted: weights trained under one set of statistics are wrong under another (a prototype
replayed with recomputed statistics fell after 310 steps). Fit them once, from the first
data (e.g. the random episodes), and ship them with the model.

The latent vector is fed to the network as is: it has no data statistics, and it is
learned in the network's normalised input space.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as functional
from torch import Tensor, nn

from drake_metaloco.learning.dataset import TransitionArrays, TransitionDataset
from drake_metaloco.learning.models.file_format import load_tagged, save_tagged

#: Tag and version of the file written by ``ForwardModel.save``.
MODEL_FILE_FORMAT = "drake_metaloco.forward_model"
MODEL_FILE_VERSION = 1


@dataclass(frozen=True)
class ForwardModelConfig:
    """Sizes of the forward model.

    ``input_std_floor`` bounds how much a nearly constant input column (e.g. a blocked
    joint) is magnified; ``delta_std_floor`` only avoids dividing by zero for a column that
    never changes.
    """

    state_dim: int
    action_dim: int
    latent_dim: int = 0
    hidden_sizes: tuple[int, ...] = (256, 256)
    input_std_floor: float = 1e-3
    delta_std_floor: float = 1e-6

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden_sizes", tuple(int(size) for size in self.hidden_sizes))
        if self.state_dim < 1 or self.action_dim < 1 or self.latent_dim < 0:
            raise ValueError(f"invalid dimensions in {self}")
        if any(size < 1 for size in self.hidden_sizes):
            raise ValueError(f"hidden sizes must be positive, got {self.hidden_sizes}")
        if self.input_std_floor <= 0.0 or self.delta_std_floor <= 0.0:
            raise ValueError("std floors must be positive")


class ForwardModel(nn.Module):
    """MLP forward model with stored, frozen z-score normalisation.

    ``model(state, action, latent=None)`` returns the predicted next state for batches of
    shape (..., state_dim) and (..., action_dim); ``latent`` is (latent_dim,) or (...,
    latent_dim). Before ``set_normalization`` the statistics are the identity.
    """

    def __init__(self, config: ForwardModelConfig) -> None:
        super().__init__()
        self.config = config
        self.metadata: dict[str, Any] = {}
        input_dim = config.state_dim + config.action_dim
        sizes = (input_dim + config.latent_dim, *config.hidden_sizes, config.state_dim)
        self.layers = nn.ModuleList(
            nn.Linear(size_in, size_out)
            for size_in, size_out in zip(sizes[:-1], sizes[1:], strict=True)
        )
        self.register_buffer("input_mean", torch.zeros(input_dim))
        self.register_buffer("input_std", torch.ones(input_dim))
        self.register_buffer("delta_mean", torch.zeros(config.state_dim))
        self.register_buffer("delta_std", torch.ones(config.state_dim))
        self.register_buffer("normalization_fitted", torch.zeros((), dtype=torch.bool))

    @property
    def is_normalization_fitted(self) -> bool:
        """Whether ``set_normalization`` has been called (statistics are then frozen)."""
        return bool(self.normalization_fitted)

    @property
    def device(self) -> torch.device:
        """The device of the weights."""
        return self.input_mean.device

    def set_normalization(
        self,
        data: TransitionDataset | TransitionArrays | tuple[np.ndarray, np.ndarray, np.ndarray],
        *,
        overwrite: bool = False,
    ) -> None:
        """Fit the z-score statistics to transitions and freeze them.

        ``data`` is a dataset (its training split is used) or (states, actions,
        next_states) arrays. Refitting a fitted model raises unless ``overwrite=True``,
        because its weights were trained under the old statistics.
        """
        if self.is_normalization_fitted and not overwrite:
            raise RuntimeError(
                "normalisation is already fitted and frozen; pass overwrite=True to refit "
                "(the weights will then need retraining)"
            )
        arrays = data.train_arrays() if isinstance(data, TransitionDataset) else data
        states, actions, next_states = (np.asarray(array, dtype=np.float64) for array in arrays)
        if states.shape[0] < 2:
            raise ValueError("need at least two transitions to fit normalisation statistics")
        self._check_shapes(states, actions, next_states)
        inputs = np.concatenate([states, actions], axis=1)
        deltas = next_states - states
        floor_in, floor_delta = self.config.input_std_floor, self.config.delta_std_floor
        with torch.no_grad():
            for buffer, values in (
                (self.input_mean, inputs.mean(axis=0)),
                (self.input_std, np.maximum(inputs.std(axis=0), floor_in)),
                (self.delta_mean, deltas.mean(axis=0)),
                (self.delta_std, np.maximum(deltas.std(axis=0), floor_delta)),
            ):
                buffer.copy_(torch.as_tensor(values, dtype=buffer.dtype))
            self.normalization_fitted.fill_(True)

    def predict_normalized_delta(
        self, state: Tensor, action: Tensor, latent: Tensor | None = None
    ) -> Tensor:
        """The network's raw output: the z-scored state change (what the loss compares)."""
        inputs = torch.cat((state, action), dim=-1).sub_(self.input_mean).div_(self.input_std)
        if self.config.latent_dim:
            if latent is None:
                raise ValueError(
                    f"this model needs a latent vector of size {self.config.latent_dim}"
                )
            latent = latent.to(inputs.dtype).expand(*inputs.shape[:-1], self.config.latent_dim)
            inputs = torch.cat((inputs, latent), dim=-1)
        elif latent is not None:
            raise ValueError("this model has no latent input (latent_dim = 0)")
        return normalized_mlp(list(self.parameters()), inputs)

    def forward(self, state: Tensor, action: Tensor, latent: Tensor | None = None) -> Tensor:
        """The predicted next state s + Δs, in the state's own units."""
        normalized_delta = self.predict_normalized_delta(state, action, latent)
        return torch.addcmul(state + self.delta_mean, normalized_delta, self.delta_std)

    def folded(self) -> FoldedForwardModel:
        """The same function with the normalisation folded into the first and last layers.

        Fewer operations per call, for the many small batched calls of a planner. It is a
        snapshot: take a new one after the weights change (planners take one per step).
        """
        return FoldedForwardModel(self)

    def normalized_delta_target(self, state: Tensor, next_state: Tensor) -> Tensor:
        """The z-scored true state change, the regression target."""
        return (next_state - state - self.delta_mean) / self.delta_std

    def loss(
        self,
        state: Tensor,
        action: Tensor,
        next_state: Tensor,
        latent: Tensor | None = None,
    ) -> Tensor:
        """Mean squared error in z-scored delta space (every state entry counts equally)."""
        prediction = self.predict_normalized_delta(state, action, latent)
        return functional.mse_loss(prediction, self.normalized_delta_target(state, next_state))

    def save(self, path: str | os.PathLike, metadata: dict[str, Any] | None = None) -> None:
        """Write weights, config, normalisation and metadata to one file.

        ``metadata`` (default: ``self.metadata``) must hold only plain values - str, int,
        float, bool, None, lists, tuples and dicts with str keys - so that the file loads
        with ``torch.load(weights_only=True)``.
        """
        metadata = dict(self.metadata if metadata is None else metadata)
        config = asdict(self.config)
        config["hidden_sizes"] = list(config["hidden_sizes"])
        state_dict = {name: value.cpu() for name, value in self.state_dict().items()}
        contents = {"config": config, "state_dict": state_dict, "metadata": metadata}
        save_tagged(path, MODEL_FILE_FORMAT, MODEL_FILE_VERSION, contents)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        *,
        device: str | torch.device = "cpu",
        state_dim: int | None = None,
        action_dim: int | None = None,
        latent_dim: int | None = None,
    ) -> ForwardModel:
        """Read a model written by ``save``, in eval mode on ``device``.

        The expected sizes, where given, are checked. Raises ``ValueError`` naming the file
        for an unreadable or corrupted file, another format or version, or weights whose
        shapes do not match.
        """
        contents = load_tagged(path, MODEL_FILE_FORMAT, MODEL_FILE_VERSION, "forward-model")
        try:
            config = ForwardModelConfig(**contents["config"])
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{path}: invalid model config ({error})") from error
        for name, expected in (
            ("state_dim", state_dim),
            ("action_dim", action_dim),
            ("latent_dim", latent_dim),
        ):
            if expected is not None and getattr(config, name) != expected:
                raise ValueError(
                    f"{path}: model has {name} = {getattr(config, name)}, expected {expected}"
                )
        model = cls(config)
        state_dict = contents.get("state_dict")
        if not isinstance(state_dict, dict):
            raise ValueError(f"{path}: no weights in the file")
        try:
            model.load_state_dict(state_dict)
        except RuntimeError as error:
            raise ValueError(f"{path}: weights do not match the stored config: {error}") from error
        if not all(bool(torch.isfinite(value).all()) for value in state_dict.values()):
            raise ValueError(f"{path}: weights contain NaN or infinite values")
        model.metadata = dict(contents.get("metadata") or {})
        return model.to(device).eval()

    def _check_shapes(
        self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray
    ) -> None:
        config = self.config
        if (
            states.ndim != 2
            or states.shape[1] != config.state_dim
            or next_states.shape != states.shape
            or actions.shape != (states.shape[0], config.action_dim)
        ):
            raise ValueError(
                f"expected states/next_states (N, {config.state_dim}) and actions "
                f"(N, {config.action_dim}); got {states.shape}, {next_states.shape}, "
                f"{actions.shape}"
            )


class FoldedForwardModel:
    """A snapshot of a ``ForwardModel`` with its z-scoring folded into the weights.

    W1 ((x - mean) / std) + b1 = (W1 / std) x + (b1 - (W1 / std) mean) for the first layer,
    and s + mean_delta + std_delta (W h + b) = s + (std_delta W) h + (std_delta b +
    mean_delta) for the last, so a call is a concatenation and the matrix products.
    """

    def __init__(self, model: ForwardModel) -> None:
        config = model.config
        self.latent_dim = config.latent_dim
        normalized_inputs = config.state_dim + config.action_dim
        first, *middle, last = model.layers
        first_weight = first.weight.clone()
        first_weight[:, :normalized_inputs] /= model.input_std
        first_bias = first.bias - first_weight[:, :normalized_inputs] @ model.input_mean
        last_weight = last.weight * model.delta_std.unsqueeze(1)
        self._last_bias = last.bias * model.delta_std + model.delta_mean
        self._layers = [(first_bias, first_weight.t())]
        self._layers += [(layer.bias, layer.weight.t()) for layer in middle]
        self._last_weight_transposed = last_weight.t()

    def __call__(self, state: Tensor, action: Tensor, latent: Tensor | None = None) -> Tensor:
        """The predicted next state, as ``ForwardModel.forward`` (up to rounding)."""
        if self.latent_dim and latent is None:
            raise ValueError(f"this model needs a latent vector of size {self.latent_dim}")
        if not self.latent_dim and latent is not None:
            raise ValueError("this model has no latent input (latent_dim = 0)")
        if state.dim() != 2 or action.dim() != 2:  # addmm takes matrices; planners pass them
            batch_shape = torch.broadcast_shapes(state.shape[:-1], action.shape[:-1])
            flat = [
                value.expand(*batch_shape, value.shape[-1]).reshape(-1, value.shape[-1])
                for value in (state, action)
            ]
            if latent is not None:
                latent = latent.expand(*batch_shape, self.latent_dim).reshape(-1, self.latent_dim)
            next_state = self(flat[0], flat[1], latent)
            return next_state.reshape(*batch_shape, next_state.shape[-1])
        if latent is None:
            hidden = torch.cat((state, action), dim=-1)
        else:
            latent = latent.to(state.dtype).expand(state.shape[0], self.latent_dim)
            hidden = torch.cat((state, action, latent), dim=-1)
        for bias, weight_transposed in self._layers:
            hidden = torch.relu_(torch.addmm(bias, hidden, weight_transposed))
        return torch.addmm(state + self._last_bias, hidden, self._last_weight_transposed)


def fit_forward_model(
    model: ForwardModel,
    dataset: TransitionDataset,
    *,
    epochs: int = 5,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    generator: torch.Generator | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    latent: Tensor | None = None,
) -> dict[str, Any]:
    """Train ``model`` on the dataset's training split with Adam; returns the losses.

    Training continues from the current weights (incremental, as in the paper's
    Algorithm 1: a few epochs after each episode). Pass the same ``optimizer`` each time to
    keep Adam's moment estimates too. Fits the normalisation first if it is not fitted.
    ``latent`` is a fixed condition vector for models with latent_dim > 0.

    Returns ``train_loss`` (mean over the last epoch), ``heldout_loss`` (nan without
    held-out episodes), ``train_loss_per_epoch``, ``steps`` and ``train_transitions``.
    """
    train = dataset.train_arrays()
    if train.num_transitions == 0:
        raise ValueError("the dataset has no training transitions")
    if not model.is_normalization_fitted:
        model.set_normalization(dataset)
    device = model.device
    states, actions, next_states = (
        torch.as_tensor(array, dtype=torch.float32, device=device) for array in train
    )
    if latent is not None:
        latent = latent.to(device)
    optimizer = optimizer or torch.optim.Adam(model.parameters(), lr=learning_rate)
    num_rows = states.shape[0]
    losses_per_epoch: list[float] = []
    steps = 0
    model.train()
    for _ in range(epochs):
        order = torch.randperm(num_rows, generator=generator).to(device)
        total, count = 0.0, 0
        for start in range(0, num_rows, batch_size):
            rows = order[start : start + batch_size]
            loss = model.loss(states[rows], actions[rows], next_states[rows], latent)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * rows.shape[0]
            count += rows.shape[0]
            steps += 1
        losses_per_epoch.append(total / count)
    model.eval()
    return {
        "train_loss": losses_per_epoch[-1] if losses_per_epoch else math.nan,
        "heldout_loss": evaluate_forward_model(model, dataset.heldout_arrays(), latent=latent),
        "train_loss_per_epoch": losses_per_epoch,
        "steps": steps,
        "train_transitions": num_rows,
    }


def evaluate_forward_model(
    model: ForwardModel,
    arrays: TransitionArrays | tuple[np.ndarray, np.ndarray, np.ndarray],
    *,
    latent: Tensor | None = None,
    batch_size: int = 8192,
) -> float:
    """Mean z-scored-delta MSE of ``model`` on transitions; nan when there are none."""
    states, actions, next_states = (
        torch.as_tensor(np.asarray(array), dtype=torch.float32, device=model.device)
        for array in arrays
    )
    if states.shape[0] == 0:
        return math.nan
    total = 0.0
    with torch.inference_mode():
        for start in range(0, states.shape[0], batch_size):
            rows = slice(start, start + batch_size)
            prediction = model.predict_normalized_delta(states[rows], actions[rows], latent)
            target = model.normalized_delta_target(states[rows], next_states[rows])
            total += float(((prediction - target) ** 2).sum())
    return total / (states.shape[0] * states.shape[1])


def normalized_mlp(weights: Sequence[Tensor], inputs: Tensor) -> Tensor:
    """The forward model's network on z-scored inputs (latent appended), as tensors.

    ``weights`` is [W_0, b_0, W_1, b_1, ...] in ``ForwardModel.parameters()`` order; this
    is ``ForwardModel.predict_normalized_delta`` after its input normalisation, so that
    working copies of the weights can be evaluated and differentiated without a module.
    """
    hidden = inputs
    last = len(weights) // 2 - 1
    for index in range(last + 1):
        hidden = functional.linear(hidden, weights[2 * index], weights[2 * index + 1])
        if index < last:
            hidden = torch.relu(hidden)
    return hidden


def normalized_inputs(model: ForwardModel, states: Tensor, actions: Tensor) -> Tensor:
    """The z-scored (state, action) rows the network sees before the latent is appended."""
    return (torch.cat((states, actions), dim=-1) - model.input_mean) / model.input_std


def with_latent(inputs: Tensor, latent: Tensor) -> Tensor:
    """``inputs`` (..., D) with ``latent`` (L,) or (..., L) appended to every row."""
    return torch.cat((inputs, latent.expand(*inputs.shape[:-1], latent.shape[-1])), dim=-1)
