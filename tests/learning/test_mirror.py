"""Mirror maps: signed permutations that are their own inverse."""

import numpy as np
import pytest
import torch

from drake_metaloco.learning.dataset import TransitionDataset
from drake_metaloco.learning.mirror import Mirror, mirror_dataset, with_mirror_images


def _swap_mirror() -> Mirror:
    names = ("left_a", "right_a", "roll", "pitch")
    return Mirror.from_names(
        names,
        lambda n: n.replace("left", "X").replace("right", "left").replace("X", "right"),
        lambda n: n == "roll",
    )


def test_from_names_swaps_and_negates():
    mirror = _swap_mirror()
    np.testing.assert_array_equal(mirror(np.array([1.0, 2.0, 3.0, 4.0])), [2.0, 1.0, -3.0, 4.0])
    values = torch.arange(8, dtype=torch.float32).reshape(2, 4)
    assert torch.equal(mirror(mirror(values)), values)


def test_a_map_that_is_not_its_own_inverse_is_refused():
    with pytest.raises(ValueError, match="identity"):
        Mirror([1, 2, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="not an entry"):
        Mirror.from_names(("a", "b"), lambda n: n + "_x", lambda n: False)


def test_mirrored_dataset_keeps_episodes_and_split():
    rng = np.random.default_rng(0)
    dataset = TransitionDataset(4, 4, heldout_fraction=0.25)
    for length in (5, 6, 7, 8):
        dataset.add_episode(rng.normal(size=(length + 1, 4)), rng.normal(size=(length, 4)))
    mirror = _swap_mirror()
    mirrored = mirror_dataset(dataset, mirror, mirror)
    assert mirrored.episode_lengths == dataset.episode_lengths
    back = mirror_dataset(mirrored, mirror, mirror)
    for i in range(dataset.num_episodes):
        for original, twice in zip(dataset.episode(i), back.episode(i), strict=True):
            np.testing.assert_allclose(twice, original)
    doubled = with_mirror_images(dataset, mirror, mirror)
    assert len(doubled) == 2 * len(dataset)
    np.testing.assert_allclose(doubled.episode(4).states, mirror(dataset.episode(0).states))
