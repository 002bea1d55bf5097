"""iCEM (Pinneri et al., CoRL 2020) behind the planner interface."""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

from drake_metaloco.learning.planning.colored_noise import colored_noise
from drake_metaloco.learning.planning.planners import WarmStartedPlanner


class ICEMPlanner(WarmStartedPlanner):
    """iCEM (Pinneri et al., CoRL 2020): CEM with coloured noise, a shrinking population,
    elites kept from one iteration (and one control step) to the next, and the mean as a
    candidate.

    Iteration i draws ``population * population_decay**-i`` sequences (at least twice the
    elites) of coloured noise with exponent ``noise_exponent`` along the horizon around
    the mean, and projects them onto the constraints after the noise is drawn, so every
    candidate obeys every limit. The best ``keep_elite_fraction`` of the elites join the
    next iteration's candidates; at the first iteration of a step those of the previous
    step, shifted by one step and projected again. The last iteration also scores the
    mean. Mean and std are refitted to the elites with ``momentum`` (the share of the old
    value kept). Returns the first action of the best sequence seen, or of the mean with
    ``return_mean_elites``.
    """

    budget_options = ("population", "iterations", "horizon")  # 2 540 rows per step

    def __init__(
        self,
        *planning: Any,
        population: int = 100,
        iterations: int = 3,
        elite_fraction: float = 0.1,
        population_decay: float = 1.25,
        noise_exponent: float = 2.0,
        keep_elite_fraction: float = 0.3,
        momentum: float = 0.1,
        std_floor: float = 0.05,
        initial_std: float | Tensor | None = None,
        return_mean_elites: bool = False,
        **common: Any,
    ) -> None:
        super().__init__(*planning, **common)
        if population < 2 or iterations < 1 or population_decay < 1.0:
            raise ValueError("need population >= 2, iterations >= 1 and population_decay >= 1")
        if not 0.0 < elite_fraction <= 1.0 or not 0.0 <= keep_elite_fraction <= 1.0:
            raise ValueError("elite_fraction must be in (0, 1], keep_elite_fraction in [0, 1]")
        if not 0.0 <= momentum < 1.0 or noise_exponent < 0.0:
            raise ValueError("need 0 <= momentum < 1 and noise_exponent >= 0")
        self.iterations = int(iterations)
        self.num_elites = max(2, round(elite_fraction * population))
        self.populations = [
            max(round(population / population_decay**i), 2 * self.num_elites)
            for i in range(self.iterations)
        ]
        self.num_kept = round(keep_elite_fraction * self.num_elites)
        self.noise_exponent = float(noise_exponent)
        self.momentum = float(momentum)
        self.std_floor = float(std_floor)
        self.return_mean_elites = return_mean_elites
        self.initial_std = self._initial_std(initial_std)
        # Most rows per step: every population, the kept elites at every iteration (the
        # previous step's at the first), the mean at the last.
        rows = sum(self.populations) + self.iterations * self.num_kept + 1
        self.model_evaluations_per_step = rows * self.horizon

    def _shifted(self, history: Tensor) -> tuple[Tensor, Tensor | None]:
        """The previous step's mean and kept elites shifted by one step, not yet projected
        (`_plan` projects the elites with the first iteration's samples, in one pass, onto
        the limits that hold after `history`: they move with the last actions)."""
        previous = self._previous_mean
        if previous is None:
            return history[-1].expand(self.horizon, -1).clone(), None
        previous = torch.as_tensor(previous, dtype=torch.float32, device=self.device)
        if previous.dim() != 3 or previous.shape[1:] != (self.horizon, self.sampler.action_dim):
            raise ValueError(
                f"warm_start must have shape (1 + kept elites, {self.horizon}, "
                f"{self.sampler.action_dim}), got {tuple(previous.shape)}"
            )
        shifted = torch.cat((previous[:, 1:], previous[:, -1:]), dim=1)
        return shifted[0], (shifted[1:] if len(shifted) > 1 else None)

    def _colored_raw(self, mean: Tensor, std: Tensor, count: int) -> Tensor:
        """`count` raw sequences around `mean`, step-major (H, N, A) as the projection
        reads them fastest."""
        noise = colored_noise(
            self.noise_exponent,
            (count, self.sampler.action_dim, self.horizon),
            generator=self.generator,
            device=self.device,
        ).permute(2, 0, 1)
        return torch.addcmul(mean.unsqueeze(1), noise, std.unsqueeze(1))

    def _plan(
        self, state: Tensor, history: Tensor, commanded_velocity: float, latent: Tensor | None
    ) -> Tensor:
        mean, carried = self._shifted(history)
        std = self.initial_std
        best_return, best_action = -math.inf, mean[0]
        elites = None
        for iteration, count in enumerate(self.populations):
            # One projection per iteration (its cost is per call, not per row): the samples,
            # at the first iteration the carried elites, at the last the mean.
            raw = [self._colored_raw(mean, std, count)]
            if iteration == 0 and carried is not None:
                raw.append(carried.transpose(0, 1))
            last = iteration == self.iterations - 1
            if last:
                raw.append(mean.unsqueeze(1))
            projected = self.sampler.project(torch.cat(raw, dim=1).transpose(0, 1), history)
            if iteration > 0 and elites is not None and self.num_kept:
                # The previous iteration's elites (already feasible) before the mean.
                sequences = torch.cat(
                    (projected[:count], elites[: self.num_kept], projected[count:])
                )
            else:
                sequences = projected
            returns = self._returns(state, sequences, commanded_velocity, latent)
            elite_returns, elite_rows = torch.topk(returns, self.num_elites, sorted=True)
            if float(elite_returns[0]) > best_return:
                best_return = float(elite_returns[0])
                best_action = sequences[elite_rows[0], 0]
            elites = sequences[elite_rows]
            mean = torch.lerp(elites.mean(dim=0), mean, self.momentum)
            std = torch.lerp(elites.std(dim=0, correction=0), std, self.momentum)
            std = std.clamp(min=self.std_floor)
        self._previous_mean = torch.cat((mean.unsqueeze(0), elites[: self.num_kept]))
        self.last_predicted_return = best_return
        if self.return_mean_elites:
            return self._first_action_in_bounds(mean[0], history)
        return best_action.clone()
