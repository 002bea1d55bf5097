"""The meta-trained model: θ*, one latent per condition, and its file."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from typing import Any

import torch
from torch import Tensor

from drake_metaloco.learning.models.file_format import load_tagged, save_tagged
from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig

#: Tag and version of the file written by ``MetaModel.save``.
META_MODEL_FILE_FORMAT = "drake_metaloco.meta_model"
META_MODEL_FILE_VERSION = 1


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
        config = asdict(self.model.config)
        config["hidden_sizes"] = list(config["hidden_sizes"])
        state_dict = self.model.state_dict()

        def stored(value: Tensor | None) -> Tensor | None:
            return None if value is None else value.detach().cpu().clone()

        contents = {
            "model_config": config,
            "state_dict": {name: value.detach().cpu() for name, value in state_dict.items()},
            "latents": stored(self.latents),
            "output_shift": stored(self.output_shift),
            "output_scale": stored(self.output_scale),
            "condition_names": list(self.condition_names),
            "metadata": dict(self.metadata),
        }
        save_tagged(path, META_MODEL_FILE_FORMAT, META_MODEL_FILE_VERSION, contents)

    @classmethod
    def load(cls, path: str | os.PathLike, *, device: str | torch.device = "cpu") -> MetaModel:
        """Read a file written by ``save``, the model in eval mode on ``device``.

        Raises ``ValueError`` naming the file for an unreadable or corrupted file, another
        format or version, or contents that do not fit together.
        """
        contents = load_tagged(path, META_MODEL_FILE_FORMAT, META_MODEL_FILE_VERSION, "meta-model")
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
