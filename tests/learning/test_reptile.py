"""Reptile meta-training: latents that separate tasks, the decaying step, files round-trip."""

import math

import numpy as np
import pytest
import torch

from drake_metaloco.learning.dataset import TransitionArrays, TransitionDataset
from drake_metaloco.learning.meta.reptile import ReptileConfig, meta_step_size, meta_train
from drake_metaloco.learning.models.forward_model import (
    ForwardModel,
    ForwardModelConfig,
    normalized_inputs,
    normalized_mlp,
    with_latent,
)
from drake_metaloco.learning.models.meta_model import MetaModel

DT = 0.1
THETAS = (-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0)
RNG = np.random.default_rng(0)
STATE_MATRIX = 0.5 * RNG.normal(size=(4, 4))
ACTION_MATRIX = RNG.normal(size=(4, 2))
TASK_DIRECTION = np.array([1.0, -1.0, 0.5, 2.0])


def task_arrays(theta: float, rows: int, seed: int) -> TransitionArrays:
    """s' = s + dt (A s + b θ + B a): one task of the family per θ."""
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(rows, 4))
    actions = rng.uniform(-1.0, 1.0, size=(rows, 2))
    rates = states @ STATE_MATRIX.T + theta * TASK_DIRECTION + actions @ ACTION_MATRIX.T
    return TransitionArrays(
        *(array.astype(np.float32) for array in (states, actions, states + DT * rates))
    )


FAST = ReptileConfig(
    outer_iterations=400, inner_steps=10, inner_batch_size=128, latent_dim=4, log_every=100
)


@pytest.fixture(scope="module")
def trained() -> MetaModel:
    data = [task_arrays(theta, 2000, seed) for seed, theta in enumerate(THETAS)]
    heldout = [task_arrays(theta, 500, 100 + seed) for seed, theta in enumerate(THETAS)]
    return meta_train(
        data,
        FAST,
        hidden_sizes=(32, 32),
        heldout=heldout,
        condition_names=[f"theta_{theta:+.2f}" for theta in THETAS],
    )


def mean_loss(meta_model: MetaModel, arrays: TransitionArrays, latent: torch.Tensor) -> float:
    states, actions, next_states = (torch.as_tensor(array) for array in arrays)
    with torch.no_grad():
        return float(meta_model.model.loss(states, actions, next_states, latent))


def brief_meta_train(**fit_settings) -> MetaModel:
    """A short Reptile run (latents still poorly fitted), with the given fit phase."""
    config = ReptileConfig(**BRIEF, **fit_settings)
    return meta_train(FIT_DATA, config, hidden_sizes=(16,), heldout=FIT_HELDOUT)


@pytest.fixture(scope="module")
def brief() -> MetaModel:
    return brief_meta_train()


def assert_fit_lowers_each_heldout_loss(fit: dict, plain: MetaModel) -> None:
    for name in plain.condition_names:
        assert fit["heldout_loss_before"][name] == pytest.approx(
            plain.metadata["meta_training"]["heldout_loss"][name]
        )
        assert fit["heldout_loss_after"][name] < 0.9 * fit["heldout_loss_before"][name]


def test_meta_step_decays_linearly_from_beta_to_zero():
    config = ReptileConfig(outer_iterations=1000, meta_step=0.3)
    assert meta_step_size(0, config) == pytest.approx(0.3)
    assert meta_step_size(500, config) == pytest.approx(0.15)
    assert meta_step_size(999, config) == pytest.approx(0.3 / 1000)
    assert meta_step_size(1000, config) == 0.0
    steps = [meta_step_size(n, config) for n in range(1001)]
    assert all(later < earlier for earlier, later in zip(steps, steps[1:], strict=False))


def test_progress_reports_the_decayed_step_and_the_last_step_is_tiny():
    reports = []
    data = [task_arrays(theta, 200, seed) for seed, theta in enumerate(THETAS[:2])]
    config = ReptileConfig(
        outer_iterations=20, inner_steps=2, inner_batch_size=64, latent_dim=2, log_every=5
    )
    meta_train(data, config, hidden_sizes=(8,), progress=lambda n, info: reports.append((n, info)))
    assert [n for n, _ in reports] == [5, 10, 15, 20]
    assert reports[-1][1]["meta_step"] == pytest.approx(0.3 / 20)
    assert all(math.isfinite(info["loss"]) for _, info in reports)


def test_meta_training_fits_every_task_and_adaptation_helps(trained):
    log = trained.metadata["meta_training"]
    for name in trained.condition_names:
        history = log["loss_history"][name]
        assert history[-1] < 0.2 * history[0]
        assert log["heldout_loss"][name] < 0.05
        assert log["heldout_loss_adapted"][name] < log["heldout_loss"][name]
    assert log["train_transitions"] == [2000] * 4
    assert log["config"]["outer_iterations"] == 400


def test_each_latent_fits_its_own_task_best(trained):
    for index, theta in enumerate(THETAS):
        arrays = task_arrays(theta, 300, 500 + index)
        losses = [mean_loss(trained, arrays, latent) for latent in trained.latents]
        assert int(np.argmin(losses)) == index, losses
        assert min(losses) < 0.2 * sorted(losses)[1]


def test_normalisation_is_fitted_on_all_tasks_together(trained):
    data = [task_arrays(theta, 2000, seed) for seed, theta in enumerate(THETAS)]
    inputs = np.concatenate([np.concatenate([d.states, d.actions], axis=1) for d in data])
    np.testing.assert_allclose(trained.model.input_mean.numpy(), inputs.mean(axis=0), atol=1e-5)
    assert trained.model.is_normalization_fitted


def test_only_the_trained_condition_latent_moves_and_the_run_is_reproducible():
    data = [task_arrays(theta, 300, seed) for seed, theta in enumerate(THETAS)]
    config = ReptileConfig(outer_iterations=1, inner_steps=3, inner_batch_size=64, latent_dim=3)
    global_state = torch.random.get_rng_state()
    first = meta_train(data, config, hidden_sizes=(8,))
    assert torch.equal(torch.random.get_rng_state(), global_state)
    initial = torch.randn(4, 3, generator=torch.Generator().manual_seed(config.seed))
    assert not torch.allclose(first.latents[0], initial[0])
    assert torch.equal(first.latents[1:], initial[1:])
    second = meta_train(data, config, hidden_sizes=(8,))
    assert torch.equal(first.latents, second.latents)
    for a, b in zip(first.model.parameters(), second.model.parameters(), strict=True):
        assert torch.equal(a, b)


def test_interpolated_latents_move_by_the_meta_step():
    data = [task_arrays(theta, 300, seed) for seed, theta in enumerate(THETAS[:2])]
    settings = {"outer_iterations": 1, "inner_steps": 3, "latent_dim": 3, "meta_step": 0.25}
    kept = meta_train(data, ReptileConfig(**settings), hidden_sizes=(8,))
    lerped = meta_train(
        data, ReptileConfig(**settings, interpolate_latents=True), hidden_sizes=(8,)
    )
    initial = torch.randn(2, 3, generator=torch.Generator().manual_seed(0))
    expected = initial[0] + 0.25 * (kept.latents[0] - initial[0])
    torch.testing.assert_close(lerped.latents[0], expected)


FIT_DATA = [task_arrays(theta, 1000, seed) for seed, theta in enumerate(THETAS)]
FIT_HELDOUT = [task_arrays(theta, 300, 100 + seed) for seed, theta in enumerate(THETAS)]
BRIEF = {"outer_iterations": 40, "inner_steps": 5, "inner_batch_size": 128, "latent_dim": 4}


def test_latent_fit_moves_only_the_latents_and_lowers_each_heldout_loss(brief):
    fitted = brief_meta_train(latent_fit_steps=200, latent_fit_learning_rate=0.05)
    for a, b in zip(brief.model.parameters(), fitted.model.parameters(), strict=True):
        assert torch.equal(a, b)
    assert_fit_lowers_each_heldout_loss(fitted.metadata["meta_training"]["latent_fit"], brief)
    for index, heldout in enumerate(FIT_HELDOUT):
        assert mean_loss(fitted, heldout, fitted.latents[index]) < mean_loss(
            brief, heldout, brief.latents[index]
        )


def test_joint_fit_trains_weights_and_latents_and_lowers_each_heldout_loss(brief):
    fitted = brief_meta_train(joint_fit_steps=400, joint_fit_learning_rate=3e-3)
    assert not torch.equal(next(brief.model.parameters()), next(fitted.model.parameters()))
    assert not torch.equal(brief.latents, fitted.latents)
    fit = fitted.metadata["meta_training"]["joint_fit"]
    assert_fit_lowers_each_heldout_loss(fit, brief)
    for name in fitted.condition_names:
        assert fitted.metadata["meta_training"]["heldout_loss"][name] == pytest.approx(
            fit["heldout_loss_after"][name]
        )
    # Each latent still fits its own task best.
    for index, theta in enumerate(THETAS):
        arrays = task_arrays(theta, 300, 500 + index)
        losses = [mean_loss(fitted, arrays, latent) for latent in fitted.latents]
        assert int(np.argmin(losses)) == index, losses


def test_linear_decay_settles_a_fit_that_a_constant_rate_leaves_noisy():
    # Noisy targets: at a large constant rate Adam keeps jumping around the best fit.
    noisy = [
        TransitionArrays(
            arrays.states,
            arrays.actions,
            arrays.next_states
            + np.random.default_rng(7 + index)
            .normal(0.0, 0.05, arrays.next_states.shape)
            .astype(np.float32),
        )
        for index, arrays in enumerate(FIT_DATA)
    ]
    losses = {}
    for decay in ("constant", "linear"):
        config = ReptileConfig(
            **BRIEF,
            joint_fit_steps=400,
            joint_fit_learning_rate=3e-2,
            fit_learning_rate_decay=decay,
        )
        fitted = meta_train(noisy, config, hidden_sizes=(16,), heldout=FIT_HELDOUT)
        losses[decay] = fitted.metadata["meta_training"]["joint_fit"]["heldout_loss_after"]
    for name, loss in losses["linear"].items():
        assert loss < 0.7 * losses["constant"][name], losses


def test_accepts_transition_datasets_and_evaluates_their_heldout_split():
    datasets = []
    for seed, theta in enumerate(THETAS[:2]):
        dataset = TransitionDataset(4, 2, heldout_fraction=0.25)
        for episode in range(4):
            dataset.add_episode(*task_arrays(theta, 50, 10 * seed + episode))
        datasets.append(dataset)
    config = ReptileConfig(outer_iterations=10, inner_steps=2, inner_batch_size=32, latent_dim=2)
    meta_model = meta_train(datasets, config, hidden_sizes=(8,))
    log = meta_model.metadata["meta_training"]
    assert log["train_transitions"] == [150, 150]
    assert all(math.isfinite(value) for value in log["heldout_loss_adapted"].values())
    assert meta_model.condition_names == ("condition_0", "condition_1")


def test_save_and_load_round_trip_gives_identical_predictions(trained, tmp_path):
    path = tmp_path / "meta.pt"
    trained.metadata["source"] = {"experts": ["a", "b"], "note": "test"}
    trained.save(path)
    loaded = MetaModel.load(path)
    arrays = task_arrays(THETAS[2], 50, 7)
    states, actions = torch.as_tensor(arrays.states), torch.as_tensor(arrays.actions)
    with torch.no_grad():
        for index in range(trained.num_conditions):
            expected = trained.model(states, actions, trained.latent(index))
            assert torch.equal(loaded.model(states, actions, loaded.latent(index)), expected)
    assert loaded.condition_names == trained.condition_names
    assert loaded.metadata == trained.metadata
    assert loaded.latent("theta_+0.33").shape == (4,)
    assert not loaded.model.training


def test_corrupted_or_mismatched_files_raise_value_error(trained, tmp_path):
    path = tmp_path / "meta.pt"
    trained.save(path)
    content = path.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(content[: len(content) // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a model at all" * 10)
    for bad in (truncated, garbage):
        with pytest.raises(ValueError, match=str(bad.name)):
            MetaModel.load(bad)

    contents = torch.load(path, weights_only=True)
    cases = {
        "format": "drake_metaloco.forward_model",
        "format_version": 99,
        "latents": torch.zeros(3, 7),
        "condition_names": ["only_one"],
    }
    for key, value in cases.items():
        altered = dict(contents, **{key: value})
        torch.save(altered, tmp_path / "altered.pt")
        with pytest.raises(ValueError):
            MetaModel.load(tmp_path / "altered.pt")
    nan_latents = dict(contents, latents=torch.full_like(contents["latents"], math.nan))
    torch.save(nan_latents, tmp_path / "nan.pt")
    with pytest.raises(ValueError, match="NaN"):
        MetaModel.load(tmp_path / "nan.pt")
    with pytest.raises(FileNotFoundError):
        MetaModel.load(tmp_path / "missing.pt")


def test_unsaveable_metadata_is_refused(trained, tmp_path):
    meta_model = MetaModel(trained.model, trained.latents, trained.condition_names)
    meta_model.metadata = {"array": np.zeros(3)}
    with pytest.raises(TypeError):
        meta_model.save(tmp_path / "meta.pt")


def test_normalized_mlp_matches_the_forward_model(trained):
    arrays = task_arrays(THETAS[0], 20, 3)
    states, actions = torch.as_tensor(arrays.states), torch.as_tensor(arrays.actions)
    latent = trained.latent(0)
    weights = list(trained.model.parameters())
    with torch.no_grad():
        direct = trained.model.predict_normalized_delta(states, actions, latent)
        inputs = with_latent(normalized_inputs(trained.model, states, actions), latent)
        torch.testing.assert_close(normalized_mlp(weights, inputs), direct)


@pytest.mark.parametrize(
    "settings",
    [
        {"outer_iterations": 0},
        {"inner_optimizer": "rmsprop"},
        {"meta_step": 0.0},
        {"meta_step": 1.5},
        {"inner_learning_rate": -1.0},
        {"latent_dim": 0},
        {"loss_units": "mine"},
        {"latent_fit_steps": -1},
        {"joint_fit_steps": -1},
        {"joint_fit_learning_rate": -1e-4},
        {"latent_fit_learning_rate": 0.0},
        {"fit_learning_rate_decay": "cosine"},
    ],
)
def test_invalid_configs_are_refused(settings):
    with pytest.raises(ValueError):
        ReptileConfig(**settings)


def test_mismatched_inputs_are_refused():
    data = [task_arrays(theta, 50, seed) for seed, theta in enumerate(THETAS[:2])]
    config = ReptileConfig(outer_iterations=2, inner_steps=1, latent_dim=2)
    with pytest.raises(ValueError):
        meta_train([], config)
    with pytest.raises(ValueError):
        meta_train(data, config, condition_names=["one"])
    plain = ForwardModel(ForwardModelConfig(4, 2, hidden_sizes=(8,)))
    with_latents = ForwardModel(ForwardModelConfig(4, 2, latent_dim=2, hidden_sizes=(8,)))
    for model, latents, names in (
        (plain, torch.zeros(2, 2), ("a", "b")),
        (with_latents, torch.zeros(2, 3), ("a", "b")),
        (with_latents, torch.zeros(2, 2), ("a",)),
        (with_latents, torch.zeros(2, 2), ("a", "a")),
    ):
        with pytest.raises(ValueError):
            MetaModel(model, latents, names)


def test_condition_units_fit_what_barely_moves_in_one_condition():
    """Task 1's entry 0 changes about 10 times less than task 0's: a small network, which
    cannot fit everything, neglects it in pooled units and not in the task's own."""

    def arrays(small: bool, rows: int, seed: int) -> TransitionArrays:
        rng = np.random.default_rng(seed)
        states = rng.normal(size=(rows, 4))
        actions = rng.uniform(-1.0, 1.0, size=(rows, 2))
        rates = states @ STATE_MATRIX.T + actions @ ACTION_MATRIX.T
        if small:
            rates[:, 0] = 0.1 * (np.tanh(2.0 * states[:, 1]) * states[:, 2] - actions[:, 0])
        next_states = states + DT * rates
        return TransitionArrays(*(a.astype(np.float32) for a in (states, actions, next_states)))

    data = [arrays(False, 3000, 0), arrays(True, 3000, 1)]
    test = arrays(True, 1000, 2)
    errors = {}
    for units in ("pooled", "condition"):
        config = ReptileConfig(
            outer_iterations=1000,
            inner_steps=5,
            inner_batch_size=128,
            latent_dim=2,
            inner_optimizer="adam",
            inner_learning_rate=3e-3,
            loss_units=units,
        )
        meta_model = meta_train(data, config, hidden_sizes=(16,))
        states, actions, next_states = (torch.as_tensor(a) for a in test)
        with torch.no_grad():
            predicted = meta_model.model(states, actions, meta_model.latent(1))
        truth = next_states[:, 0] - states[:, 0]
        errors[units] = float((predicted[:, 0] - next_states[:, 0]).square().mean() / truth.var())
    assert errors["condition"] < 0.5 * errors["pooled"], errors


def test_condition_outputs_round_trip_and_are_checked(tmp_path):
    data = [task_arrays(theta, 400, seed) for seed, theta in enumerate(THETAS[:2])]
    config = ReptileConfig(
        outer_iterations=4, inner_steps=1, inner_batch_size=64, latent_dim=2, condition_outputs=True
    )
    meta_model = meta_train(data, config, hidden_sizes=(8,))
    assert meta_model.output_shift.shape == meta_model.output_scale.shape == (2, 4)
    assert bool((meta_model.output_scale > 0).all())
    meta_model.save(tmp_path / "m.pt")
    loaded = MetaModel.load(tmp_path / "m.pt")
    for condition in (0, 1):
        for mine, theirs in zip(
            meta_model.delta_normalization(condition),
            loaded.delta_normalization(condition),
            strict=True,
        ):
            torch.testing.assert_close(mine, theirs)
    for bad, message in (
        ({"output_shift": torch.zeros(3, 4), "output_scale": torch.ones(3, 4)}, "must have shape"),
        ({"output_shift": torch.zeros(2, 4)}, "come together"),
    ):
        with pytest.raises(ValueError, match=message):
            MetaModel(meta_model.model, meta_model.latents, meta_model.condition_names, **bad)
