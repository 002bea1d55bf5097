"""The forward model: fits known dynamics, keeps its normalisation, files round-trip."""

import numpy as np
import pytest
import torch

from drake_metaloco.learning import (
    ForwardModel,
    ForwardModelConfig,
    TransitionDataset,
    fit_forward_model,
)

STATE_SCALES = np.array([1.0, 0.01, 5.0, 0.1])  # units that differ as a robot's do


def linear_dataset(episodes=40, length=50, seed=0) -> TransitionDataset:
    """s' = s + M s + B a with known M, B; states of very different scales."""
    rng = np.random.default_rng(seed)
    # Each entry's change scales with the entry, so the deltas differ in scale as well.
    state_matrix = 0.1 * STATE_SCALES[:, None] * rng.normal(size=(4, 4)) / STATE_SCALES
    action_matrix = 0.1 * rng.normal(size=(4, 2)) * STATE_SCALES[:, None]
    dataset = TransitionDataset(4, 2, heldout_fraction=0.2)
    for _ in range(episodes):
        states = rng.normal(size=(length, 4)) * STATE_SCALES
        actions = rng.uniform(-1.0, 1.0, size=(length, 2))
        next_states = states + states @ state_matrix.T + actions @ action_matrix.T
        dataset.add_episode(states, actions, next_states=next_states)
    return dataset


def small_model(latent_dim=0, seed=0) -> ForwardModel:
    torch.manual_seed(seed)
    return ForwardModel(ForwardModelConfig(4, 2, latent_dim=latent_dim, hidden_sizes=(64, 64)))


def test_fits_known_linear_dynamics_to_low_error():
    dataset = linear_dataset()
    model = small_model()
    losses = fit_forward_model(
        model, dataset, epochs=40, batch_size=128, generator=torch.Generator().manual_seed(0)
    )
    assert losses["heldout_loss"] < 0.01, losses
    assert losses["train_loss_per_epoch"][-1] < losses["train_loss_per_epoch"][0]
    states, actions, next_states = (torch.tensor(a) for a in dataset.heldout_arrays())
    with torch.no_grad():
        predicted = model(states, actions)
    # Every entry's change, even one a hundred times smaller than another's, is predicted
    # well: the unexplained fraction of each delta's variance is small.
    true_delta = next_states - states
    unexplained = ((predicted - next_states) ** 2).mean(dim=0) / true_delta.var(dim=0)
    assert float(unexplained.max()) < 0.02, unexplained


def test_training_continues_from_the_current_weights_and_normalisation_stays_frozen():
    dataset = linear_dataset(episodes=10)
    model = small_model()
    first = fit_forward_model(model, dataset, epochs=5, batch_size=64)
    statistics = {name: buffer.clone() for name, buffer in model.named_buffers()}
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    second = fit_forward_model(model, dataset, epochs=5, batch_size=64, optimizer=optimizer)
    assert second["train_loss_per_epoch"][0] < first["train_loss_per_epoch"][0]
    for name, buffer in model.named_buffers():
        assert torch.equal(buffer, statistics[name]), name
    assert second["steps"] == 5 * -(-second["train_transitions"] // 64)
    with pytest.raises(RuntimeError, match="frozen"):
        model.set_normalization(dataset)
    model.set_normalization(dataset, overwrite=True)


def test_normalisation_statistics_and_std_floors():
    model = small_model()
    states = np.zeros((10, 4))
    states[:, 0] = np.arange(10.0)
    actions = np.ones((10, 2))  # constant column: std floored
    model.set_normalization((states, actions, states))
    assert model.is_normalization_fitted
    assert float(model.input_std[0]) == pytest.approx(np.arange(10.0).std(), rel=1e-6)
    assert float(model.input_std[-1]) == pytest.approx(model.config.input_std_floor)
    assert float(model.delta_std[0]) == pytest.approx(model.config.delta_std_floor)
    loss = model.loss(*(torch.tensor(a, dtype=torch.float32) for a in (states, actions, states)))
    assert torch.isfinite(loss)


def test_outputs_are_next_states_and_the_folded_model_agrees():
    dataset = linear_dataset(episodes=5)
    model = small_model(latent_dim=3)
    model.set_normalization(dataset)
    states, actions, _ = (torch.tensor(a) for a in dataset.train_arrays())
    latent = torch.randn(3)
    with torch.no_grad():
        predicted = model(states, actions, latent)
        delta = model.predict_normalized_delta(states, actions, latent)
        folded = model.folded()(states, actions, latent)
    torch.testing.assert_close(predicted, states + model.delta_mean + delta * model.delta_std)
    torch.testing.assert_close(folded, predicted, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="latent"):
        model(states, actions)
    with pytest.raises(ValueError, match="no latent"):
        small_model()(states, actions, latent)


def test_save_load_round_trip_gives_identical_outputs(tmp_path):
    dataset = linear_dataset(episodes=5)
    model = small_model(latent_dim=2)
    fit_forward_model(model, dataset, epochs=1, latent=torch.zeros(2))
    path = tmp_path / "model.pt"
    model.save(path, metadata={"condition": "default", "episodes": 5, "seeds": [1, 2]})
    loaded = ForwardModel.load(path, state_dim=4, action_dim=2)
    assert loaded.config == model.config
    assert loaded.metadata == {"condition": "default", "episodes": 5, "seeds": [1, 2]}
    assert loaded.is_normalization_fitted and not loaded.training
    states, actions, _ = (torch.tensor(a) for a in dataset.train_arrays())
    latent = torch.randn(2)
    with torch.no_grad():
        assert torch.equal(loaded(states, actions, latent), model(states, actions, latent))
    with pytest.raises(TypeError, match="metadata"):
        model.save(tmp_path / "bad.pt", metadata={"array": np.zeros(3)})


def test_corrupted_wrong_or_mismatched_files_give_value_errors(tmp_path):
    model = small_model()
    path = tmp_path / "model.pt"
    model.save(path)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[:200])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"garbage")
    for broken in (truncated, garbage):
        with pytest.raises(ValueError, match=broken.name):
            ForwardModel.load(broken)
    contents = torch.load(path, weights_only=True)
    other = tmp_path / "other.pt"
    torch.save({"format": "something else"}, other)
    with pytest.raises(ValueError, match="not a forward-model file"):
        ForwardModel.load(other)
    contents["config"]["state_dim"] = 5  # weights no longer fit the config
    mismatched = tmp_path / "mismatched.pt"
    torch.save(contents, mismatched)
    with pytest.raises(ValueError, match="do not match"):
        ForwardModel.load(mismatched)
    with pytest.raises(ValueError, match="state_dim = 4, expected 34"):
        ForwardModel.load(path, state_dim=34)
    contents["config"]["state_dim"] = 4
    contents["format_version"] = 99
    future = tmp_path / "future.pt"
    torch.save(contents, future)
    with pytest.raises(ValueError, match="version 99"):
        ForwardModel.load(future)
    with pytest.raises(FileNotFoundError):
        ForwardModel.load(tmp_path / "missing.pt")
