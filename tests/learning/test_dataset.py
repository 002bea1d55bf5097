"""The transition dataset: episodes in, a deterministic split by episode, files."""

import numpy as np
import pytest

from drake_metaloco.learning import TransitionDataset


def random_episode(rng, length, state_dim=3, action_dim=2):
    return rng.normal(size=(length + 1, state_dim)), rng.normal(size=(length, action_dim))


def filled(heldout_fraction=0.25, episodes=10, seed=0) -> TransitionDataset:
    rng = np.random.default_rng(seed)
    dataset = TransitionDataset(3, 2, heldout_fraction=heldout_fraction)
    for index in range(episodes):
        dataset.add_episode(*random_episode(rng, 5 + index))
    return dataset


def test_episodes_become_aligned_transitions():
    rng = np.random.default_rng(0)
    states, actions = random_episode(rng, 4)
    dataset = TransitionDataset(3, 2, heldout_fraction=0.0)
    dataset.add_episode(states, actions)
    train = dataset.train_arrays()
    assert len(dataset) == 4 and dataset.num_episodes == 1
    np.testing.assert_allclose(train.states, states[:-1], rtol=1e-6)
    np.testing.assert_allclose(train.next_states, states[1:], rtol=1e-6)
    np.testing.assert_allclose(train.actions, actions, rtol=1e-6)
    assert train.states.dtype == np.float32
    # Explicit next states work too.
    dataset.add_episode(states[:-1], actions, next_states=states[1:] + 1.0)
    assert len(dataset) == 8 and dataset.episode_lengths == [4, 4]


def test_split_is_by_episode_deterministic_and_stable_as_episodes_arrive():
    dataset = filled(heldout_fraction=0.25, episodes=10)
    heldout = [index for index in range(10) if dataset.is_heldout(index)]
    assert heldout == [3, 7]
    assert len(dataset.heldout_arrays().states) == (5 + 3) + (5 + 7)
    assert len(dataset.train_arrays().states) + len(dataset.heldout_arrays().states) == len(dataset)
    again = filled(heldout_fraction=0.25, episodes=10)
    np.testing.assert_array_equal(dataset.train_arrays().states, again.train_arrays().states)
    # Adding episodes never moves an earlier episode between splits.
    more = filled(heldout_fraction=0.25, episodes=20)
    assert [index for index in range(10) if more.is_heldout(index)] == heldout
    assert [index for index in range(20) if TransitionDataset(1, 1).is_heldout(index)] == [9, 19]


def test_there_is_always_a_training_episode():
    for fraction in (0.0, 0.1, 0.5, 0.99):
        dataset = filled(heldout_fraction=fraction, episodes=1)
        assert len(dataset.train_arrays().states) > 0
    empty = filled(heldout_fraction=0.0, episodes=3).heldout_arrays()
    assert empty.states.shape == (0, 3) and empty.actions.shape == (0, 2)
    with pytest.raises(ValueError, match="heldout_fraction"):
        TransitionDataset(3, 2, heldout_fraction=1.0)


def test_bad_episodes_are_refused():
    dataset = TransitionDataset(3, 2)
    with pytest.raises(ValueError, match="one row more"):
        dataset.add_episode(np.zeros((4, 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="shape"):
        dataset.add_episode(np.zeros((5, 4)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        dataset.add_episode(np.full((5, 3), np.nan), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="at least one"):
        dataset.add_episode(np.zeros((1, 3)), np.zeros((0, 2)))
    assert dataset.num_episodes == 0


def test_save_and_load_round_trip_exactly(tmp_path):
    dataset = filled(heldout_fraction=0.25, episodes=6)
    path = tmp_path / "data.bin"  # saved under exactly this name
    dataset.save(path)
    loaded = TransitionDataset.load(path)
    assert loaded.episode_lengths == dataset.episode_lengths
    assert loaded.heldout_fraction == dataset.heldout_fraction
    for split in ("train_arrays", "heldout_arrays"):
        for mine, theirs in zip(getattr(loaded, split)(), getattr(dataset, split)(), strict=True):
            np.testing.assert_array_equal(mine, theirs)


def test_unreadable_or_inconsistent_files_give_value_errors(tmp_path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"definitely not a zip archive")
    with pytest.raises(ValueError, match="garbage.npz"):
        TransitionDataset.load(garbage)
    partial = tmp_path / "partial.npz"
    np.savez(partial, states=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="missing"):
        TransitionDataset.load(partial)
    good = tmp_path / "good.npz"
    filled(episodes=2).save(good)
    contents = dict(np.load(good))
    contents["episode_lengths"] = contents["episode_lengths"] + 1
    broken = tmp_path / "broken.npz"
    np.savez(broken, **contents)
    with pytest.raises(ValueError, match="inconsistent"):
        TransitionDataset.load(broken)
    with pytest.raises(FileNotFoundError):
        TransitionDataset.load(tmp_path / "nothing.npz")
