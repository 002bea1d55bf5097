"""Left-right mirror symmetry of transitions: a signed permutation of vector entries.

A robot that is symmetric about its sagittal (x-z) plane, mirrored, is the same robot
with its left and right legs swapped. A transition (s, a, s′) mirrored entry by entry is
then a valid transition of the mirrored condition (a push to the left becomes one to the
right, a missing front-right leg a missing front-left one). Mirroring doubles a
condition's data for free, or gives the data of its mirror image.

Reflecting y → −y maps a rotation by θ about an axis u to a rotation by −θ about the
reflected axis: angles about x and z (roll, yaw, a hip-roll joint with axis x) change
sign, angles about y (pitch, hip pitch, knee) keep it; angular velocities follow their
angles, linear velocities their components (lateral velocity changes sign).

The maps themselves are built from entry names by the robot's side (see
`drake_metaloco.blocks.observation.observation_mirror`); this module knows no robot.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from drake_metaloco.learning.dataset import TransitionDataset


class Mirror:
    """y = sign * x[permutation]: one entry each from the mirrored entry, maybe negated.

    Args:
        permutation: for each output entry, the input entry it comes from.
        signs: +1 or −1 per output entry.
    """

    def __init__(self, permutation: Sequence[int], signs: Sequence[float]) -> None:
        self.permutation = np.asarray(permutation, dtype=np.int64)
        self.signs = np.asarray(signs, dtype=np.float64)
        size = len(self.permutation)
        if sorted(self.permutation.tolist()) != list(range(size)):
            raise ValueError(f"permutation must hold each of 0..{size - 1} once")
        if self.signs.shape != (size,) or not np.all(np.abs(self.signs) == 1.0):
            raise ValueError("signs must be one +1 or -1 per entry")
        if not self.is_involution():
            raise ValueError("a mirror applied twice must be the identity")

    @classmethod
    def from_names(
        cls,
        names: Sequence[str],
        mirror_name: Callable[[str], str],
        negated: Callable[[str], bool],
    ) -> Mirror:
        """The mirror that sends entry `name` to entry `mirror_name(name)`, negated where
        `negated(name)`. Every mirrored name must be one of `names`."""
        index = {name: i for i, name in enumerate(names)}
        if len(index) != len(names):
            raise ValueError("entry names must be distinct")
        permutation, signs = [], []
        for name in names:
            source = mirror_name(name)
            if source not in index:
                raise ValueError(f"the mirror of {name!r}, {source!r}, is not an entry")
            permutation.append(index[source])
            signs.append(-1.0 if negated(name) else 1.0)
        return cls(permutation, signs)

    @property
    def size(self) -> int:
        return len(self.permutation)

    def is_involution(self) -> bool:
        twice = self.permutation[self.permutation]
        signs_twice = self.signs * self.signs[self.permutation]
        return bool(np.all(twice == np.arange(self.size)) and np.all(signs_twice == 1.0))

    def __call__(self, values: np.ndarray | Tensor) -> np.ndarray | Tensor:
        """Mirrors the last axis of an array or tensor."""
        if values.shape[-1] != self.size:
            raise ValueError(f"expected {self.size} entries in the last axis, got {values.shape}")
        if isinstance(values, Tensor):
            permutation = torch.as_tensor(self.permutation, device=values.device)
            signs = torch.as_tensor(self.signs, dtype=values.dtype, device=values.device)
            return values[..., permutation] * signs
        return np.asarray(values)[..., self.permutation] * self.signs


def mirror_dataset(
    dataset: TransitionDataset, state_mirror: Mirror, action_mirror: Mirror
) -> TransitionDataset:
    """The dataset of the mirror-image episodes, in the same order (so the same split)."""
    mirrored = TransitionDataset(
        dataset.state_dim, dataset.action_dim, heldout_fraction=dataset.heldout_fraction
    )
    for index in range(dataset.num_episodes):
        episode = dataset.episode(index)
        mirrored.add_episode(
            state_mirror(episode.states),
            action_mirror(episode.actions),
            state_mirror(episode.next_states),
        )
    return mirrored


def with_mirror_images(
    dataset: TransitionDataset, state_mirror: Mirror, action_mirror: Mirror
) -> TransitionDataset:
    """The dataset's episodes followed by their mirror images: twice the data of a
    condition that is its own mirror image (flat ground, a fore-aft push)."""
    doubled = TransitionDataset(
        dataset.state_dim, dataset.action_dim, heldout_fraction=dataset.heldout_fraction
    )
    for source in (dataset, mirror_dataset(dataset, state_mirror, action_mirror)):
        for index in range(source.num_episodes):
            doubled.add_episode(*source.episode(index))
    return doubled
