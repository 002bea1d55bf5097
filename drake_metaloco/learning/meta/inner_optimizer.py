"""Adam or SGD over a fixed list of tensors, reset for each of many short runs."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import torch
from torch import Tensor

InnerOptimizerName = Literal["adam", "sgd"]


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
