"""Coloured (power-law) Gaussian noise along a sequence's time axis, as iCEM samples it.

Noise with power spectral density S(f) ∝ 1 / f**β: β = 0 is white, β = 1 pink, β = 2
brown (a random walk's). Pinneri et al. (iCEM, CoRL 2020) found β ≈ 2-3 best for
locomotion: smoother action sequences, fewer samples for the same cost. Generated in the
frequency domain (Timmer & König's method, as the `colorednoise` package does): complex
Gaussian amplitudes scaled by f**(-β/2), transformed back by an inverse real FFT, and
scaled to unit variance per entry.
"""

from __future__ import annotations

import torch
from torch import Tensor


def colored_noise(
    beta: float,
    shape: tuple[int, ...],
    *,
    generator: torch.Generator | None = None,
    device: str | torch.device = "cpu",
) -> Tensor:
    """Standard-normal noise of `shape` whose last axis has spectrum ∝ 1/f**beta.

    Every entry has unit variance (exactly, in distribution); entries along the other
    axes are independent.
    """
    if beta < 0:
        raise ValueError(f"beta must be non-negative, got {beta}")
    *batch, length = shape
    if length < 1:
        raise ValueError("the last axis must have at least one entry")
    frequencies = torch.fft.rfftfreq(length, device=device)
    # Below the lowest resolvable frequency the power law is cut off (as `colorednoise`).
    frequencies[0] = 1.0 / length
    scale = frequencies.pow(-beta / 2.0)
    real = torch.randn((*batch, len(frequencies)), generator=generator, device=device)
    imaginary = torch.randn((*batch, len(frequencies)), generator=generator, device=device)
    # The mean term (and, for an even length, the Nyquist term) is real.
    imaginary[..., 0] = 0.0
    weights = torch.full_like(scale, 4.0)  # a complex term and its mirror image: 2² · 1
    weights[0] = 1.0
    if length % 2 == 0:
        imaginary[..., -1] = 0.0
        weights[-1] = 1.0
    variance = (weights * scale**2).sum() / length**2  # of each output entry
    noise = torch.fft.irfft(torch.complex(real, imaginary) * scale, n=length, dim=-1)
    return noise / variance.sqrt()
