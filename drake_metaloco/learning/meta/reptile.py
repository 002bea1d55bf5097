"""First-order Reptile meta-training with one latent vector per condition (paper III-B, Alg. 3).

One forward model θ* is meta-trained on the data of N training conditions (friction,
blocked motor, ...). Condition i has its own latent vector C_i fed to the input layer.
Outer iteration n takes condition i = n mod N, copies θ ← θ*, runs ``inner_steps``
optimiser steps on minibatches of D_i updating θ and C_i, then moves θ* a decaying step
towards θ: θ* ← θ* + (1 − n/N_outer)·β·(θ − θ*). C_i keeps its inner-loop value (it belongs
to condition i; the outer step only averages the shared weights).

Where the paper's Algorithm 3, its text and the authors' code differ, the
choices are ``ReptileConfig``'s fields (documented there): the inner optimiser (SGD at 0.1
on the *mean* squared error is the authors' SGD at 1e-4 on their *summed* one; Adam at
~1e-3 is insensitive to the loss scale), one inner step on 500 rows, minibatches drawn
with replacement, and the latents kept out of the outer interpolation unless
``interpolate_latents``. What each choice measured is in the README's meta-learning
section.

Efficiency: one working copy of the weights is allocated once; every outer iteration
copies θ* into it, steps it with a small hand-written foreach Adam/SGD (state zeroed, not
reallocated) and lerps θ* towards it. Inputs and targets are z-scored once up front.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal, get_args

import numpy as np
import torch
from torch import Tensor

from drake_metaloco.learning.dataset import TransitionArrays
from drake_metaloco.learning.meta.condition_tasks import (
    ConditionTask,
    TaskData,
    condition_loss_weights,
    condition_output_normalization,
    mean_loss,
    minibatch,
    prepare_task,
    split_conditions,
    task_loss,
)
from drake_metaloco.learning.meta.inner_optimizer import InnerOptimizer, InnerOptimizerName
from drake_metaloco.learning.models.forward_model import (
    ForwardModel,
    ForwardModelConfig,
    normalized_mlp,
    with_latent,
)
from drake_metaloco.learning.models.meta_model import MetaModel

LossUnits = Literal["pooled", "condition"]
FitDecay = Literal["constant", "linear"]
#: ``progress(iteration, info)``; info has condition, loss (mean inner loss), meta_step.
ProgressCallback = Callable[[int, Mapping[str, Any]], None]


@dataclass(frozen=True)
class ReptileConfig:
    """Hyperparameters of Algorithm 3; defaults are the authors' (their code's settings),
    with the learning rate converted to the mean loss (module docstring).

    ``latent_learning_rate`` (None: ``inner_learning_rate``) lets the latent move faster
    than the weights. ``latent_init_std`` is that of ``nn.Embedding``, which the authors
    used: the latents live in the z-scored input space, where inputs have unit spread.
    ``log_every`` sets how often the progress callback and the loss history are fed.

    ``joint_fit_steps`` > 0 adds a phase after the outer loop: θ* and all latents trained
    together by Adam (``joint_fit_learning_rate``), each step on one condition's minibatch,
    the conditions in turn, in the inner loop's loss. Reptile leaves θ* where a few inner
    steps adapt well from; this moves it to where the latents alone fit each condition,
    which is what the online adapter mostly relies on at small inner learning rates.

    ``latent_fit_steps`` > 0 adds a last phase: θ* frozen, each condition's latent is fitted
    to it by ``latent_fit_steps`` Adam steps (``latent_fit_learning_rate``) on minibatches
    of that condition's data.
    ``fit_learning_rate_decay="linear"`` takes both fits' learning rates linearly to zero
    over their steps, as the outer step is, so they end on a settled θ* rather than on
    the noise of their last minibatches.
    The outer loop leaves each latent as its last inner loop ended, fitted to that loop's
    adapted weights rather than to θ*, which is what the adapter starts from.
    """

    outer_iterations: int = 5000
    inner_steps: int = 10
    inner_optimizer: InnerOptimizerName = "sgd"
    inner_learning_rate: float = 0.1
    latent_learning_rate: float | None = None
    inner_batch_size: int = 500
    meta_step: float = 0.3
    latent_dim: int = 10
    latent_init_std: float = 1.0
    interpolate_latents: bool = False
    loss_units: LossUnits = "pooled"
    condition_outputs: bool = False
    joint_fit_steps: int = 0
    joint_fit_learning_rate: float = 1e-4
    latent_fit_steps: int = 0
    latent_fit_learning_rate: float = 0.01
    fit_learning_rate_decay: FitDecay = "constant"
    seed: int = 0
    log_every: int = 100

    def __post_init__(self) -> None:
        if self.outer_iterations < 1 or self.inner_steps < 1 or self.inner_batch_size < 1:
            raise ValueError(f"iteration counts and batch size must be positive in {self}")
        if self.inner_optimizer not in ("adam", "sgd"):
            raise ValueError(f"inner_optimizer must be 'adam' or 'sgd', got {self.inner_optimizer}")
        if self.inner_learning_rate <= 0.0 or (
            self.latent_learning_rate is not None and self.latent_learning_rate < 0.0
        ):
            raise ValueError("learning rates must be positive")
        if not 0.0 < self.meta_step <= 1.0:
            raise ValueError(f"meta_step must be in (0, 1], got {self.meta_step}")
        if self.loss_units not in ("pooled", "condition"):
            raise ValueError(f"loss_units must be 'pooled' or 'condition', got {self.loss_units!r}")
        if self.latent_dim < 1 or self.latent_init_std < 0.0 or self.log_every < 1:
            raise ValueError(f"invalid latent size, init std or log interval in {self}")
        if self.joint_fit_steps < 0 or self.joint_fit_learning_rate <= 0.0:
            raise ValueError(
                f"joint_fit_steps must be >= 0 and joint_fit_learning_rate positive in {self}"
            )
        if self.fit_learning_rate_decay not in get_args(FitDecay):
            raise ValueError(
                f"fit_learning_rate_decay must be one of {get_args(FitDecay)}, "
                f"got {self.fit_learning_rate_decay!r}"
            )
        if self.latent_fit_steps < 0 or self.latent_fit_learning_rate <= 0.0:
            raise ValueError(
                f"latent_fit_steps must be >= 0 and latent_fit_learning_rate positive in {self}"
            )

    @property
    def latent_rate(self) -> float:
        """The learning rate of the condition latents."""
        if self.latent_learning_rate is None:
            return self.inner_learning_rate
        return self.latent_learning_rate


def meta_step_size(iteration: int, config: ReptileConfig) -> float:
    """The outer step (1 − n/N_outer)·β of iteration n: β at the start, 0 at n = N_outer."""
    fraction = min(max(iteration, 0), config.outer_iterations) / config.outer_iterations
    return (1.0 - fraction) * config.meta_step


def meta_train(
    datasets: Sequence[TaskData],
    config: ReptileConfig | None = None,
    *,
    model_config: ForwardModelConfig | None = None,
    hidden_sizes: Sequence[int] = (256, 256),
    condition_names: Sequence[str] | None = None,
    heldout: Sequence[TransitionArrays | None] | None = None,
    progress: ProgressCallback | None = None,
    generator: torch.Generator | None = None,
    device: str | torch.device = "cpu",
) -> MetaModel:
    """Meta-train θ* and the condition latents on N conditions' data (Algorithm 3).

    ``datasets[i]`` is condition i's data: a ``TransitionDataset`` (training split used,
    held-out split evaluated) or (states, actions, next_states) arrays (``heldout[i]``
    evaluated if given). ``model_config`` (its latent_dim is replaced by the config's)
    or ``hidden_sizes`` set the network. The normalisation is fitted once on all
    conditions' training rows together. ``generator`` (default: seeded by ``config.seed``)
    draws the latents and minibatches; the weights are initialised from ``config.seed``
    without touching the global RNG.

    The result's ``metadata["meta_training"]`` holds the config, the per-condition loss
    history and held-out losses of θ* before and after ``inner_steps`` adaptation steps.
    """
    config = config or ReptileConfig()
    if len(datasets) < 1:
        raise ValueError("meta-training needs at least one condition's data")
    names = tuple(condition_names or (f"condition_{i}" for i in range(len(datasets))))
    if len(names) != len(datasets):
        raise ValueError(f"{len(names)} condition names for {len(datasets)} datasets")
    if heldout is not None and len(heldout) != len(datasets):
        raise ValueError(f"{len(heldout)} held-out sets for {len(datasets)} datasets")
    device = torch.device(device)
    train_arrays, heldout_arrays = split_conditions(datasets, heldout)
    model = _initial_model(train_arrays, config, model_config, hidden_sizes).to(device)
    if generator is None:
        generator = torch.Generator(device=device)
        generator.manual_seed(config.seed)
    tasks = [
        prepare_task(model, train, test, device)
        for train, test in zip(train_arrays, heldout_arrays, strict=True)
    ]
    output_shift, output_scale = _condition_units(tasks, config)
    latents = torch.randn(len(tasks), config.latent_dim, generator=generator, device=device).mul_(
        config.latent_init_std
    )
    history = _outer_loop(model, latents, tasks, config, generator, names, progress)
    trained = _Trained(model, latents, tasks, config, generator, names)
    fits = _fits_after_outer_loop(trained)  # before the evaluation: it reports the fitted θ*
    evaluation = _evaluate(trained) | fits
    metadata = {
        "meta_training": {
            "config": asdict(config),
            "conditions": list(names),
            "train_transitions": [int(task.inputs.shape[0]) for task in tasks],
            "loss_history": history,
            "log_every": config.log_every,
            **evaluation,
        }
    }
    return MetaModel(
        model,
        latents.detach(),
        names,
        metadata,
        output_shift=output_shift,
        output_scale=output_scale,
    )


def _condition_units(
    tasks: Sequence[ConditionTask], config: ReptileConfig
) -> tuple[Tensor | None, Tensor | None]:
    """Puts each condition's targets in its own output normalisation (with
    ``condition_outputs``; returns the shifts and scales) and its loss in its own units
    (with ``loss_units: condition``)."""
    output_shift = output_scale = None
    if config.condition_outputs:
        shifts, scales = [], []
        for task in tasks:
            shift, scale = condition_output_normalization(task.targets)
            task.targets = (task.targets - shift) / scale
            task.heldout_targets = (task.heldout_targets - shift) / scale
            shifts.append(shift)
            scales.append(scale)
        output_shift, output_scale = torch.stack(shifts), torch.stack(scales)
    if config.loss_units == "condition":
        for task in tasks:
            task.loss_weights = condition_loss_weights(task.targets)
    return output_shift, output_scale


def _inner_loop(
    working: list[Tensor],
    latent: Tensor,
    optimizer: InnerOptimizer,
    task: ConditionTask,
    config: ReptileConfig,
    generator: torch.Generator,
) -> Tensor:
    """``config.inner_steps`` steps of the inner optimiser on ``task``'s minibatches, from
    the working weights and latent as they are; returns the summed loss."""
    loss_sum = torch.zeros((), device=latent.device)
    for _ in range(config.inner_steps):
        inputs, targets = minibatch(task, config.inner_batch_size, generator)
        prediction = normalized_mlp(working, with_latent(inputs, latent))
        loss = task_loss(prediction, targets, task.loss_weights)
        optimizer.step(torch.autograd.grad(loss, optimizer.parameters))
        loss_sum += loss.detach()
    return loss_sum


def _outer_loop(
    model: ForwardModel,
    latents: Tensor,
    tasks: Sequence[ConditionTask],
    config: ReptileConfig,
    generator: torch.Generator,
    names: Sequence[str],
    progress: ProgressCallback | None,
) -> dict[str, list[float]]:
    """Reptile's outer loop, the conditions in turn: θ* (the model's weights) and the
    latents are updated in place. Returns each condition's mean inner loss per log period."""
    meta_weights = [parameter.detach() for parameter in model.parameters()]
    working = [weight.clone().requires_grad_(True) for weight in meta_weights]
    latent = torch.zeros(config.latent_dim, device=latents.device, requires_grad=True)
    optimizer = InnerOptimizer(
        config.inner_optimizer,
        [(working, config.inner_learning_rate), ([latent], config.latent_rate)],
    )

    history: dict[str, list[float]] = {name: [] for name in names}
    running = [0.0] * len(tasks)
    counts = [0] * len(tasks)
    model.train()
    for iteration in range(config.outer_iterations):
        index = iteration % len(tasks)
        task = tasks[index]
        with torch.no_grad():
            torch._foreach_copy_(working, meta_weights)
            latent.copy_(latents[index])
        optimizer.reset()
        loss_sum = _inner_loop(working, latent, optimizer, task, config, generator)
        step = meta_step_size(iteration, config)
        with torch.no_grad():
            torch._foreach_lerp_(meta_weights, working, step)
            if config.interpolate_latents:
                latents[index].lerp_(latent, step)
            else:
                latents[index].copy_(latent)
        running[index] += float(loss_sum) / config.inner_steps
        counts[index] += 1
        last = iteration == config.outer_iterations - 1
        if (iteration + 1) % config.log_every == 0 or last:
            losses = {name: running[i] / counts[i] for i, name in enumerate(names) if counts[i]}
            for name, value in losses.items():
                history[name].append(value)
            if progress is not None:
                progress(
                    iteration + 1,
                    {
                        "condition": index,
                        "loss": sum(losses.values()) / len(losses),
                        "losses": losses,
                        "meta_step": step,
                    },
                )
            running = [0.0] * len(tasks)
            counts = [0] * len(tasks)
    model.eval()
    return history


def _fits_after_outer_loop(trained: _Trained) -> dict[str, dict[str, dict[str, float]]]:
    """The optional phases after the outer loop: the joint fit of θ* and the latents, then
    the latents' fit to the frozen θ*; each one's held-out losses before and after."""
    config, tasks = trained.config, trained.tasks
    fits = {}
    for key, steps, learning_rate, fit_weights in (
        ("joint_fit", config.joint_fit_steps, config.joint_fit_learning_rate, True),
        (
            "latent_fit",
            config.latent_fit_steps * len(tasks),
            config.latent_fit_learning_rate,
            False,
        ),
    ):
        if steps:
            fits[key] = _fit_after_outer_loop(
                trained, steps=steps, learning_rate=learning_rate, fit_weights=fit_weights
            )
    return fits


def _initial_model(
    train_arrays: Sequence[TransitionArrays],
    config: ReptileConfig,
    model_config: ForwardModelConfig | None,
    hidden_sizes: Sequence[int],
) -> ForwardModel:
    """Random θ* (seeded, global RNG untouched) with statistics over all conditions."""
    first = train_arrays[0]
    if model_config is None:
        model_config = ForwardModelConfig(
            state_dim=first.states.shape[1],
            action_dim=first.actions.shape[1],
            latent_dim=config.latent_dim,
            hidden_sizes=tuple(hidden_sizes),
        )
    else:
        settings = asdict(model_config)
        settings["latent_dim"] = config.latent_dim
        model_config = ForwardModelConfig(**settings)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        model = ForwardModel(model_config)
    model.set_normalization(
        tuple(np.concatenate([arrays[part] for arrays in train_arrays]) for part in range(3))
    )
    return model


@dataclass
class _Trained:
    """θ* and the latents after the outer loop, with what the later phases need."""

    model: ForwardModel
    latents: Tensor
    tasks: Sequence[ConditionTask]
    config: ReptileConfig
    generator: torch.Generator
    names: Sequence[str]


def _fit_after_outer_loop(
    trained: _Trained,
    *,
    steps: int,
    learning_rate: float,
    fit_weights: bool,
) -> dict[str, dict[str, float]]:
    """Adam on the latents, and on θ* with ``fit_weights``, one condition's minibatch per
    step, the conditions in turn; θ* and ``latents`` are updated in place. Each latent is
    its own leaf, so a step moves only its condition's latent. Returns the held-out losses
    before and after."""
    model, latents, tasks, config, generator, names = (
        getattr(trained, field.name) for field in fields(trained)
    )
    weights = [parameter if fit_weights else parameter.detach() for parameter in model.parameters()]
    task_latents = [latent.clone().requires_grad_(True) for latent in latents]

    def heldout_losses() -> dict[str, float]:
        return {
            name: mean_loss(weights, task_latents[i], task.heldout_inputs, task.heldout_targets)
            for i, (task, name) in enumerate(zip(tasks, names, strict=True))
        }

    before = heldout_losses()
    trained = [*weights, *task_latents] if fit_weights else task_latents
    optimizer = torch.optim.Adam(trained, lr=learning_rate)
    decay = config.fit_learning_rate_decay == "linear"
    for step in range(steps):
        if decay:
            optimizer.param_groups[0]["lr"] = learning_rate * (1.0 - step / steps)
        index = step % len(tasks)
        task = tasks[index]
        inputs, targets = minibatch(task, config.inner_batch_size, generator)
        prediction = normalized_mlp(weights, with_latent(inputs, task_latents[index]))
        loss = task_loss(prediction, targets, task.loss_weights)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        for index, latent in enumerate(task_latents):
            latents[index].copy_(latent)
    return {"heldout_loss_before": before, "heldout_loss_after": heldout_losses()}


def _evaluate(trained: _Trained) -> dict[str, dict[str, float]]:
    """Per condition: train and held-out loss of (θ*, C_i), and held-out loss after
    ``inner_steps`` inner-loop steps from them on the condition's training data."""
    model, latents, tasks, config, generator, names = (
        getattr(trained, field.name) for field in fields(trained)
    )
    meta_weights = [parameter.detach() for parameter in model.parameters()]
    working = [weight.clone().requires_grad_(True) for weight in meta_weights]
    result: dict[str, dict[str, float]] = {"train_loss": {}, "heldout_loss": {}}
    result["heldout_loss_adapted"] = {}
    for index, (task, name) in enumerate(zip(tasks, names, strict=True)):
        latent = latents[index].clone().requires_grad_(True)
        result["train_loss"][name] = mean_loss(meta_weights, latent, task.inputs, task.targets)
        result["heldout_loss"][name] = mean_loss(
            meta_weights, latent, task.heldout_inputs, task.heldout_targets
        )
        if task.heldout_inputs.shape[0] == 0:
            result["heldout_loss_adapted"][name] = math.nan
            continue
        optimizer = InnerOptimizer(
            config.inner_optimizer,
            [(working, config.inner_learning_rate), ([latent], config.latent_rate)],
        )
        with torch.no_grad():
            torch._foreach_copy_(working, meta_weights)
        _inner_loop(working, latent, optimizer, task, config, generator)
        result["heldout_loss_adapted"][name] = mean_loss(
            working, latent, task.heldout_inputs, task.heldout_targets
        )
    return result
