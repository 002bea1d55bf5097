"""First-order Reptile meta-training with one latent vector per condition (paper III-B, Alg. 3).

One forward model θ* is meta-trained on the data of N training conditions (friction,
blocked motor, ...). Condition i has its own latent vector C_i fed to the input layer.
Outer iteration n takes condition i = n mod N, copies θ ← θ*, runs ``inner_steps``
optimiser steps on minibatches of D_i updating θ and C_i, then moves θ* a decaying step
towards θ: θ* ← θ* + (1 − n/N_outer)·β·(θ − θ*). C_i keeps its inner-loop value (it belongs
to condition i; the outer step only averages the shared weights).

Choices where the paper, its text and the authors' code differ (docs/reference-values.md):

- Inner optimiser: Algorithm 3 writes SGD, the text says Adam, the authors' code used SGD
  at lr 1e-4 on a *summed* squared error (over minibatches of 32 rows × 33 state entries).
  Our loss is the *mean* (``ForwardModel.loss``), whose gradient is 1/(rows · state_dim) of
  the sum's, so the same SGD step is lr ≈ 1e-4 · 32 · 33 ≈ 0.1 here: the default is SGD
  at 0.1. SGD at 1e-4 on the mean loss does not learn (four synthetic tasks: held-out
  loss 0.7–1.3 after 300 outer iterations, against 0.004–0.007 at 0.1).
  ``inner_optimizer="adam"`` (state reset every outer iteration) is insensitive to the
  loss scale but needs ~1e-3: at 1e-4 it was still at 0.02–0.36 after 2000 iterations.
- "500 samples per inner step": one step on 500 rows here; the authors' code walked the
  500 rows in minibatches of 32 (15 small steps per inner step).
- The authors' code also interpolated C_i with the outer step (their embeddings were in
  the state dict); ``interpolate_latents=True`` reproduces that, the default follows the
  algorithm as printed.
- Minibatches are drawn with replacement (``torch.randint``): the same as without for
  datasets much larger than the batch, and O(batch) instead of O(dataset) per step.

Efficiency: one working copy of the weights is allocated once; every outer iteration
copies θ* into it, steps it with a small hand-written foreach Adam/SGD (state zeroed, not
reallocated) and lerps θ* towards it. Inputs and targets are z-scored once up front.
"""

from __future__ import annotations

import math
import os
import zipfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Literal, get_args

import numpy as np
import torch
import torch.nn.functional as functional
from torch import Tensor

from drake_metaloco.learning.dataset import TransitionArrays, TransitionDataset
from drake_metaloco.learning.models.forward_model import (
    ForwardModel,
    ForwardModelConfig,
    _check_plain,
)

#: Tag and version of the file written by ``MetaModel.save``.
META_MODEL_FILE_FORMAT = "drake_metaloco.meta_model"
META_MODEL_FILE_VERSION = 1

InnerOptimizerName = Literal["adam", "sgd"]
LossUnits = Literal["pooled", "condition"]
FitDecay = Literal["constant", "linear"]
#: With ``loss_units="condition"``, a state entry that barely changes in one condition (a
#: locked joint's velocity) is weighted as if its spread were this fraction of the pooled.
MIN_CONDITION_SPREAD = 0.2
#: ``progress(iteration, info)``; info has condition, loss (mean inner loss), meta_step.
ProgressCallback = Callable[[int, Mapping[str, Any]], None]
TaskData = TransitionDataset | TransitionArrays | tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class ReptileConfig:
    """Hyperparameters of Algorithm 3; defaults are the authors' (reference-values.md §2),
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


class InnerOptimizer:
    """Adam or SGD over a fixed list of tensors, for many short runs from a reset state.

    ``groups`` is a list of (tensors, learning rate). The moment buffers are allocated
    once and zeroed by ``reset``, so a new run costs no allocation. Adam is torch's (no
    weight decay, no amsgrad): torch's fused kernel where this torch has it (about twice
    as fast on CPU as the foreach formula, which is the fallback).
    """

    def __init__(
        self,
        kind: InnerOptimizerName,
        groups: Sequence[tuple[Sequence[Tensor], float]],
        *,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
        fused: bool | None = None,
    ) -> None:
        if kind not in ("adam", "sgd"):
            raise ValueError(f"optimizer must be 'adam' or 'sgd', got {kind}")
        self.kind = kind
        self.groups = [(list(tensors), float(rate)) for tensors, rate in groups if tensors]
        self.parameters = [tensor for tensors, _ in self.groups for tensor in tensors]
        self.betas = betas
        self.eps = eps
        self.fused = hasattr(torch, "_fused_adam_") if fused is None else fused
        self._steps = 0
        if kind == "adam":
            self._first = [[torch.zeros_like(t) for t in tensors] for tensors, _ in self.groups]
            self._second = [[torch.zeros_like(t) for t in tensors] for tensors, _ in self.groups]
            self._counts = [
                [torch.zeros((), device=t.device) for t in tensors] for tensors, _ in self.groups
            ]

    def reset(self) -> None:
        """Forget the moment estimates (a fresh optimiser, as each inner loop starts)."""
        self._steps = 0
        if self.kind == "adam":
            for buffers in (*self._first, *self._second, *self._counts):
                torch._foreach_zero_(buffers)

    @torch.no_grad()
    def step(self, gradients: Sequence[Tensor]) -> None:
        """Apply one update; ``gradients`` are aligned with ``self.parameters``."""
        self._steps += 1
        start = 0
        for index, (tensors, rate) in enumerate(self.groups):
            grads = list(gradients[start : start + len(tensors)])
            start += len(tensors)
            if self.kind == "sgd":
                torch._foreach_add_(tensors, grads, alpha=-rate)
            elif self.fused:
                try:
                    self._fused_adam(index, tensors, grads, rate)
                except (AttributeError, RuntimeError, TypeError, NotImplementedError):
                    # This torch's private kernel differs; its argument check fails before
                    # any update, so fall back to the formula for good.
                    self.fused = False
                    self._foreach_adam(index, tensors, grads, rate)
            else:
                self._foreach_adam(index, tensors, grads, rate)

    def _fused_adam(
        self, index: int, tensors: list[Tensor], grads: list[Tensor], rate: float
    ) -> None:
        counts = self._counts[index]
        torch._foreach_add_(counts, 1.0)
        torch._fused_adam_(
            tensors,
            grads,
            self._first[index],
            self._second[index],
            [],
            counts,
            lr=rate,
            beta1=self.betas[0],
            beta2=self.betas[1],
            weight_decay=0.0,
            eps=self.eps,
            amsgrad=False,
            maximize=False,
        )

    def _foreach_adam(
        self, index: int, tensors: list[Tensor], grads: list[Tensor], rate: float
    ) -> None:
        beta1, beta2 = self.betas
        first, second = self._first[index], self._second[index]
        torch._foreach_lerp_(first, grads, 1.0 - beta1)
        torch._foreach_mul_(second, beta2)
        torch._foreach_addcmul_(second, grads, grads, value=1.0 - beta2)
        correction1 = 1.0 - beta1**self._steps
        correction2 = 1.0 - beta2**self._steps
        denominators = torch._foreach_sqrt(second)
        torch._foreach_div_(denominators, math.sqrt(correction2))
        torch._foreach_add_(denominators, self.eps)
        torch._foreach_addcdiv_(tensors, first, denominators, value=-rate / correction1)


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


@dataclass
class MetaModel:
    """The meta-trained weights θ* and one latent vector per training condition.

    ``model`` is a ``ForwardModel`` with ``latent_dim`` = ``latents.shape[1]`` whose
    normalisation was fitted on all conditions together; ``latents`` is (N, latent_dim);
    ``metadata`` holds provenance and the training log (plain values, saved with it).
    """

    model: ForwardModel
    latents: Tensor
    condition_names: tuple[str, ...]
    metadata: dict[str, Any] = field(default_factory=dict)
    #: (N, state_dim) each condition's output normalisation in the model's z-scored Δs
    #: units: its network output o means the z-scored Δs shift + scale · o. None: shared.
    output_shift: Tensor | None = None
    output_scale: Tensor | None = None

    def __post_init__(self) -> None:
        self.condition_names = tuple(str(name) for name in self.condition_names)
        if (self.output_shift is None) != (self.output_scale is None):
            raise ValueError("output_shift and output_scale come together or not at all")
        expected = (self.latents.shape[0], self.model.config.state_dim)
        for name in ("output_shift", "output_scale"):
            value = getattr(self, name)
            if value is not None and tuple(value.shape) != expected:
                raise ValueError(f"{name} must have shape {expected}, got {tuple(value.shape)}")
        latent_dim = self.model.config.latent_dim
        if latent_dim < 1:
            raise ValueError("a meta model needs a forward model with latent_dim > 0")
        if self.latents.dim() != 2 or self.latents.shape[1] != latent_dim:
            raise ValueError(
                f"latents must have shape (conditions, {latent_dim}), got "
                f"{tuple(self.latents.shape)}"
            )
        if len(self.condition_names) != self.latents.shape[0]:
            raise ValueError(
                f"{len(self.condition_names)} condition names for {self.latents.shape[0]} latents"
            )
        if len(set(self.condition_names)) != len(self.condition_names):
            raise ValueError(f"condition names must be unique, got {self.condition_names}")

    @property
    def num_conditions(self) -> int:
        """N, the number of training conditions."""
        return int(self.latents.shape[0])

    def condition_index(self, condition: int | str) -> int:
        """The row of a condition given by index or name."""
        if isinstance(condition, str):
            if condition not in self.condition_names:
                raise KeyError(f"no condition {condition!r}; known: {self.condition_names}")
            return self.condition_names.index(condition)
        if not 0 <= condition < self.num_conditions:
            raise IndexError(f"condition {condition} out of range 0..{self.num_conditions - 1}")
        return int(condition)

    def latent(self, condition: int | str) -> Tensor:
        """The latent vector C_i of one condition (a view: do not modify in place)."""
        return self.latents[self.condition_index(condition)]

    @property
    def has_condition_outputs(self) -> bool:
        """Whether every condition has its own output normalisation."""
        return self.output_shift is not None

    def delta_normalization(self, condition: int | str) -> tuple[Tensor, Tensor]:
        """(mean, std) of Δs that a ``ForwardModel`` with this condition's latent uses."""
        model = self.model
        if self.output_shift is None or self.output_scale is None:
            return model.delta_mean, model.delta_std
        index = self.condition_index(condition)
        shift, scale = self.output_shift[index], self.output_scale[index]
        return model.delta_mean + model.delta_std * shift, model.delta_std * scale

    def to(self, device: str | torch.device) -> MetaModel:
        """Move weights, latents and output normalisations to ``device`` (in place)."""
        self.model.to(device)
        self.latents = self.latents.to(device)
        if self.output_shift is not None and self.output_scale is not None:
            self.output_shift = self.output_shift.to(device)
            self.output_scale = self.output_scale.to(device)
        return self

    def save(self, path: str | os.PathLike) -> None:
        """Write weights, normalisation, latents, names and metadata to one file."""
        metadata = dict(self.metadata)
        _check_plain(metadata, "metadata")
        config = asdict(self.model.config)
        config["hidden_sizes"] = list(config["hidden_sizes"])
        state_dict = self.model.state_dict()
        torch.save(
            {
                "format": META_MODEL_FILE_FORMAT,
                "format_version": META_MODEL_FILE_VERSION,
                "model_config": config,
                "state_dict": {name: value.detach().cpu() for name, value in state_dict.items()},
                "latents": self.latents.detach().cpu().clone(),
                "output_shift": None
                if self.output_shift is None
                else self.output_shift.detach().cpu().clone(),
                "output_scale": None
                if self.output_scale is None
                else self.output_scale.detach().cpu().clone(),
                "condition_names": list(self.condition_names),
                "metadata": metadata,
            },
            path,
        )

    @classmethod
    def load(cls, path: str | os.PathLike, *, device: str | torch.device = "cpu") -> MetaModel:
        """Read a file written by ``save``, the model in eval mode on ``device``.

        Raises ``ValueError`` naming the file for an unreadable or corrupted file, another
        format or version, or contents that do not fit together.
        """
        if not os.path.exists(path):
            raise FileNotFoundError(f"no meta-model file at {path}")
        try:
            contents = torch.load(path, map_location="cpu", weights_only=True)
        except (RuntimeError, EOFError, OSError, ValueError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path}: not a readable meta-model file ({error})") from error
        except Exception as error:  # the unpickler raises many kinds on corrupted data
            raise ValueError(f"{path}: not a readable meta-model file ({error!r})") from error
        if not isinstance(contents, dict) or contents.get("format") != META_MODEL_FILE_FORMAT:
            raise ValueError(f"{path}: not a meta-model file (no '{META_MODEL_FILE_FORMAT}' tag)")
        version = contents.get("format_version")
        if version != META_MODEL_FILE_VERSION:
            raise ValueError(
                f"{path}: meta-model format version {version}, this code reads "
                f"{META_MODEL_FILE_VERSION}"
            )
        try:
            config = ForwardModelConfig(**contents["model_config"])
            model = ForwardModel(config)
            model.load_state_dict(contents["state_dict"])
            latents = contents["latents"]
            if not isinstance(latents, Tensor):
                raise TypeError("latents are not a tensor")
            shift, scale = contents.get("output_shift"), contents.get("output_scale")
            if not all(value is None or isinstance(value, Tensor) for value in (shift, scale)):
                raise TypeError("output normalisations are not tensors")
            meta_model = cls(
                model,
                latents.float(),
                tuple(contents["condition_names"]),
                dict(contents.get("metadata") or {}),
                output_shift=None if shift is None else shift.float(),
                output_scale=None if scale is None else scale.float(),
            )
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            raise ValueError(f"{path}: inconsistent meta-model file: {error}") from error
        tensors = [*model.state_dict().values(), meta_model.latents]
        tensors += [
            value
            for value in (meta_model.output_shift, meta_model.output_scale)
            if value is not None
        ]
        if not all(
            bool(torch.isfinite(value).all()) for value in tensors if value.is_floating_point()
        ):
            raise ValueError(f"{path}: weights or latents contain NaN or infinite values")
        if not model.is_normalization_fitted:
            raise ValueError(f"{path}: the stored model has no fitted normalisation")
        model.eval()
        return meta_model.to(device)


@dataclass
class _Task:
    """One condition's training rows, z-scored once, and optional held-out rows."""

    inputs: Tensor
    targets: Tensor
    heldout_inputs: Tensor
    heldout_targets: Tensor
    loss_weights: Tensor | None = None  # per state entry; None: plain mean squared error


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
    train_arrays, heldout_arrays = _split(datasets, heldout)
    model = _initial_model(train_arrays, config, model_config, hidden_sizes).to(device)
    if generator is None:
        generator = torch.Generator(device=device)
        generator.manual_seed(config.seed)
    tasks = [
        _prepare(model, train, test, device)
        for train, test in zip(train_arrays, heldout_arrays, strict=True)
    ]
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

    meta_weights = [parameter.detach() for parameter in model.parameters()]
    working = [weight.clone().requires_grad_(True) for weight in meta_weights]
    latents = torch.randn(len(tasks), config.latent_dim, generator=generator, device=device).mul_(
        config.latent_init_std
    )
    latent = torch.zeros(config.latent_dim, device=device, requires_grad=True)
    optimizer = InnerOptimizer(
        config.inner_optimizer,
        [(working, config.inner_learning_rate), ([latent], config.latent_rate)],
    )
    trainable = optimizer.parameters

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
        loss_sum = torch.zeros((), device=device)
        for _ in range(config.inner_steps):
            inputs, targets = _minibatch(task, config.inner_batch_size, generator)
            prediction = normalized_mlp(working, with_latent(inputs, latent))
            loss = _task_loss(prediction, targets, task.loss_weights)
            optimizer.step(torch.autograd.grad(loss, trainable))
            loss_sum += loss.detach()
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
                model,
                latents,
                tasks,
                config,
                generator,
                names,
                steps=steps,
                learning_rate=learning_rate,
                fit_weights=fit_weights,
            )
    evaluation = _evaluate(model, latents, tasks, config, generator, names) | fits
    settings = asdict(config)
    metadata = {
        "meta_training": {
            "config": settings,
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


def _task_loss(prediction: Tensor, targets: Tensor, weights: Tensor | None) -> Tensor:
    if weights is None:
        return functional.mse_loss(prediction, targets)
    return ((prediction - targets).square() * weights).mean()


def _split(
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


def _prepare(
    model: ForwardModel,
    train: TransitionArrays,
    test: TransitionArrays | None,
    device: torch.device,
) -> _Task:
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
    return _Task(inputs, targets, heldout_inputs, heldout_targets)


def _minibatch(task: _Task, batch_size: int, generator: torch.Generator) -> tuple[Tensor, Tensor]:
    """``batch_size`` rows drawn with replacement, or every row of a smaller dataset."""
    rows = task.inputs.shape[0]
    if rows <= batch_size:
        return task.inputs, task.targets
    index = torch.randint(rows, (batch_size,), generator=generator, device=task.inputs.device)
    return task.inputs[index], task.targets[index]


def _mean_loss(weights: Sequence[Tensor], latent: Tensor, inputs: Tensor, targets: Tensor) -> float:
    """Z-scored-delta MSE on up to 8192 rows; nan for no rows."""
    if inputs.shape[0] == 0:
        return math.nan
    with torch.no_grad():
        prediction = normalized_mlp(weights, with_latent(inputs[:8192], latent))
        return float(functional.mse_loss(prediction, targets[:8192]))


def _fit_after_outer_loop(
    model: ForwardModel,
    latents: Tensor,
    tasks: Sequence[_Task],
    config: ReptileConfig,
    generator: torch.Generator,
    names: Sequence[str],
    *,
    steps: int,
    learning_rate: float,
    fit_weights: bool,
) -> dict[str, dict[str, float]]:
    """Adam on the latents, and on θ* with ``fit_weights``, one condition's minibatch per
    step, the conditions in turn; θ* and ``latents`` are updated in place. Each latent is
    its own leaf, so a step moves only its condition's latent. Returns the held-out losses
    before and after."""
    weights = [parameter if fit_weights else parameter.detach() for parameter in model.parameters()]
    task_latents = [latent.clone().requires_grad_(True) for latent in latents]

    def heldout_losses() -> dict[str, float]:
        return {
            name: _mean_loss(weights, task_latents[i], task.heldout_inputs, task.heldout_targets)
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
        inputs, targets = _minibatch(task, config.inner_batch_size, generator)
        prediction = normalized_mlp(weights, with_latent(inputs, task_latents[index]))
        loss = _task_loss(prediction, targets, task.loss_weights)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        for index, latent in enumerate(task_latents):
            latents[index].copy_(latent)
    return {"heldout_loss_before": before, "heldout_loss_after": heldout_losses()}


def _evaluate(
    model: ForwardModel,
    latents: Tensor,
    tasks: Sequence[_Task],
    config: ReptileConfig,
    generator: torch.Generator,
    names: Sequence[str],
) -> dict[str, dict[str, float]]:
    """Per condition: train and held-out loss of (θ*, C_i), and held-out loss after
    ``inner_steps`` inner-loop steps from them on the condition's training data."""
    meta_weights = [parameter.detach() for parameter in model.parameters()]
    working = [weight.clone().requires_grad_(True) for weight in meta_weights]
    result: dict[str, dict[str, float]] = {"train_loss": {}, "heldout_loss": {}}
    result["heldout_loss_adapted"] = {}
    for index, (task, name) in enumerate(zip(tasks, names, strict=True)):
        latent = latents[index].clone().requires_grad_(True)
        result["train_loss"][name] = _mean_loss(meta_weights, latent, task.inputs, task.targets)
        result["heldout_loss"][name] = _mean_loss(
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
        for _ in range(config.inner_steps):
            inputs, targets = _minibatch(task, config.inner_batch_size, generator)
            prediction = normalized_mlp(working, with_latent(inputs, latent))
            loss = _task_loss(prediction, targets, task.loss_weights)
            optimizer.step(torch.autograd.grad(loss, optimizer.parameters))
        result["heldout_loss_adapted"][name] = _mean_loss(
            working, latent, task.heldout_inputs, task.heldout_targets
        )
    return result
