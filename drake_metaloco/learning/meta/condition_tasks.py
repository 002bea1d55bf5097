"""Each condition's rows for meta-training: z-scored once, split, minibatched, scored."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as functional
from torch import Tensor

from drake_metaloco.learning.dataset import TransitionArrays, TransitionDataset
from drake_metaloco.learning.models.forward_model import (
    ForwardModel,
    normalized_inputs,
    normalized_mlp,
    with_latent,
)

#: With ``loss_units="condition"``, a state entry that barely changes in one condition (a
#: locked joint's velocity) is weighted as if its spread were this fraction of the pooled.
MIN_CONDITION_SPREAD = 0.2
TaskData = TransitionDataset | TransitionArrays | tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass
class ConditionTask:
    """One condition's training rows, z-scored once, and optional held-out rows."""

    inputs: Tensor
    targets: Tensor
    heldout_inputs: Tensor
    heldout_targets: Tensor
    loss_weights: Tensor | None = None  # per state entry; None: plain mean squared error


def condition_output_normalization(targets: Tensor) -> tuple[Tensor, Tensor]:
    """A condition's (shift, scale) per state entry, in pooled z-scored Δs units: its
    mean and spread, the spread floored at ``MIN_CONDITION_SPREAD``."""
    if targets.shape[0] < 2:
        width = targets.shape[1]
        return torch.zeros(width).to(targets), torch.ones(width).to(targets)
    return targets.mean(dim=0), targets.std(dim=0).clamp(min=MIN_CONDITION_SPREAD)


def condition_loss_weights(targets: Tensor) -> Tensor:
    """Per state entry, 1 / (the condition's floored spread in pooled units)²: the weights
    that turn the pooled squared error into the condition's own z-scored one (at most 25)."""
    return condition_output_normalization(targets)[1].pow(-2)


def task_loss(prediction: Tensor, targets: Tensor, weights: Tensor | None) -> Tensor:
    if weights is None:
        return functional.mse_loss(prediction, targets)
    return ((prediction - targets).square() * weights).mean()


def split_conditions(
    datasets: Sequence[TaskData], heldout: Sequence[TransitionArrays | None] | None
) -> tuple[list[TransitionArrays], list[TransitionArrays | None]]:
    """Training and held-out arrays per condition."""
    train_arrays: list[TransitionArrays] = []
    heldout_arrays: list[TransitionArrays | None] = []
    for index, data in enumerate(datasets):
        if isinstance(data, TransitionDataset):
            train_arrays.append(data.train_arrays())
            test = data.heldout_arrays()
            heldout_arrays.append(test if test.num_transitions else None)
        else:
            train_arrays.append(TransitionArrays(*(np.asarray(array) for array in data)))
            heldout_arrays.append(None)
        if heldout is not None and heldout[index] is not None:
            heldout_arrays[-1] = TransitionArrays(*(np.asarray(a) for a in heldout[index]))
        if train_arrays[-1].num_transitions == 0:
            raise ValueError(f"condition {index} has no training transitions")
    return train_arrays, heldout_arrays


def prepare_task(
    model: ForwardModel,
    train: TransitionArrays,
    test: TransitionArrays | None,
    device: torch.device,
) -> ConditionTask:
    """Z-score one condition's rows once, so inner steps only index and multiply."""

    def tensors(arrays: TransitionArrays | None) -> tuple[Tensor, Tensor]:
        if arrays is None:
            width = model.config.state_dim + model.config.action_dim
            return torch.zeros(0, width, device=device), torch.zeros(
                0, model.config.state_dim, device=device
            )
        states, actions, next_states = (
            torch.as_tensor(np.asarray(array), dtype=torch.float32, device=device)
            for array in arrays
        )
        with torch.no_grad():
            return (
                normalized_inputs(model, states, actions),
                model.normalized_delta_target(states, next_states),
            )

    inputs, targets = tensors(train)
    heldout_inputs, heldout_targets = tensors(test)
    return ConditionTask(inputs, targets, heldout_inputs, heldout_targets)


def minibatch(
    task: ConditionTask, batch_size: int, generator: torch.Generator
) -> tuple[Tensor, Tensor]:
    """``batch_size`` rows drawn with replacement, or every row of a smaller dataset."""
    rows = task.inputs.shape[0]
    if rows <= batch_size:
        return task.inputs, task.targets
    index = torch.randint(rows, (batch_size,), generator=generator, device=task.inputs.device)
    return task.inputs[index], task.targets[index]


def mean_loss(weights: Sequence[Tensor], latent: Tensor, inputs: Tensor, targets: Tensor) -> float:
    """Z-scored-delta MSE on up to 8192 rows; nan for no rows."""
    if inputs.shape[0] == 0:
        return math.nan
    with torch.no_grad():
        prediction = normalized_mlp(weights, with_latent(inputs[:8192], latent))
        return float(functional.mse_loss(prediction, targets[:8192]))
