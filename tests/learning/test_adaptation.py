"""Online meta-adaptation: picks the right condition, adapts from θ*, beats a fresh model."""

import math

import numpy as np
import pytest
import torch

from drake_metaloco.learning.dataset import TransitionArrays
from drake_metaloco.learning.meta.adaptation import (
    AdaptationConfig,
    MetaAdapter,
    load_parameters_into,
    working_copy,
)
from drake_metaloco.learning.meta.reptile import MetaModel, ReptileConfig, meta_train
from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig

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


def tensors(arrays: TransitionArrays) -> tuple[torch.Tensor, ...]:
    return tuple(torch.as_tensor(array) for array in arrays)


@pytest.fixture(scope="module")
def meta_model() -> MetaModel:
    data = [task_arrays(theta, 2000, seed) for seed, theta in enumerate(THETAS)]
    config = ReptileConfig(
        outer_iterations=400, inner_steps=10, inner_batch_size=128, latent_dim=4, log_every=100
    )
    return meta_train(data, config, hidden_sizes=(32, 32))


def test_condition_losses_pick_the_right_task_from_five_transitions(meta_model):
    adapter = MetaAdapter(meta_model)
    for index, theta in enumerate(THETAS):
        for seed in range(5):
            window = task_arrays(theta, 5, 1000 + 10 * index + seed)
            losses = adapter.condition_losses(*window)
            assert losses.shape == (4,)
            assert int(torch.argmin(losses)) == index, (theta, losses)
            result = adapter.adapt(*window)
            assert result.condition_index == index
            assert result.condition_name == meta_model.condition_names[index]


def test_condition_losses_equal_the_forward_model_loss_per_latent(meta_model):
    adapter = MetaAdapter(meta_model)
    states, actions, next_states = tensors(task_arrays(THETAS[1], 5, 3))
    losses = adapter.condition_losses(states, actions, next_states)
    with torch.no_grad():
        expected = torch.stack(
            [
                meta_model.model.loss(states, actions, next_states, latent)
                for latent in meta_model.latents
            ]
        )
    torch.testing.assert_close(losses, expected)


def test_likelihoods_sum_to_one_and_follow_the_losses(meta_model):
    adapter = MetaAdapter(meta_model)
    losses = torch.tensor([0.3, 0.01, 2.0, 0.5])
    likelihoods = adapter.likelihoods(losses)
    assert float(likelihoods.sum()) == pytest.approx(1.0)
    assert int(torch.argmax(likelihoods)) == 1
    expected = torch.exp(-losses) / torch.exp(-losses).sum()
    torch.testing.assert_close(likelihoods, expected)
    sharp = MetaAdapter(meta_model, AdaptationConfig(temperature=0.01)).likelihoods(losses)
    assert float(sharp[1]) > 0.99
    huge = adapter.likelihoods(torch.tensor([1e4, 2e4, 3e4, 1e4 + 1.0]))
    assert float(huge.sum()) == pytest.approx(1.0) and int(torch.argmax(huge)) == 0
    uniform = adapter.likelihoods(torch.full((4,), math.nan))
    torch.testing.assert_close(uniform, torch.full((4,), 0.25))


def test_adapt_restarts_from_theta_star_and_leaves_it_unchanged(meta_model):
    before = [parameter.detach().clone() for parameter in meta_model.model.parameters()]
    latents_before = meta_model.latents.clone()
    adapter = MetaAdapter(meta_model, AdaptationConfig(inner_steps=5))
    window = task_arrays(THETAS[2], 5, 11)
    first = adapter.adapt(*window)
    adapter.adapt(*task_arrays(THETAS[0], 5, 12))  # a different window in between
    again = adapter.adapt(*window)
    for name, value in first.parameters.items():
        torch.testing.assert_close(again.parameters[name], value)
    torch.testing.assert_close(again.latent, first.latent)
    for parameter, original in zip(meta_model.model.parameters(), before, strict=True):
        assert torch.equal(parameter, original)
    assert torch.equal(meta_model.latents, latents_before)
    changed = [
        not torch.equal(first.parameters[name], parameter)
        for name, parameter in meta_model.model.named_parameters()
    ]
    assert all(changed)
    assert not torch.equal(first.latent, meta_model.latent(first.condition_index))
    assert first.adapted_loss < float(first.losses[first.condition_index])
    assert first.transitions == 5


def test_adapting_theta_star_beats_training_a_fresh_model_with_the_same_steps(meta_model):
    config = AdaptationConfig(window=32, inner_steps=5)
    adapter = MetaAdapter(meta_model, config)
    window = task_arrays(THETAS[3], 32, 21)
    test_states, test_actions, test_next = tensors(task_arrays(THETAS[3], 500, 22))
    result = adapter.adapt(*window)
    adapted = load_parameters_into(working_copy(meta_model), result.parameters)
    with torch.no_grad():
        meta_loss = float(adapted.loss(test_states, test_actions, test_next, result.latent))

    torch.manual_seed(5)
    fresh = ForwardModel(meta_model.model.config)
    fresh.load_state_dict(
        {
            name: value
            for name, value in meta_model.model.state_dict().items()
            if "layers" not in name
        },
        strict=False,
    )
    latent = torch.zeros(meta_model.model.config.latent_dim)
    optimizer = torch.optim.Adam(fresh.parameters(), lr=config.learning_rate)
    states, actions, next_states = tensors(window)
    for _ in range(config.inner_steps):
        optimizer.zero_grad()
        fresh.loss(states, actions, next_states, latent).backward()
        optimizer.step()
    with torch.no_grad():
        fresh_loss = float(fresh.loss(test_states, test_actions, test_next, latent))
    assert meta_loss < 0.05 * fresh_loss, (meta_loss, fresh_loss)


def test_adaptation_reduces_the_error_on_an_unseen_task(meta_model):
    theta = 0.0  # between the training tasks
    config = AdaptationConfig(window=50, inner_steps=20, learning_rate=1e-2)
    adapter = MetaAdapter(meta_model, config)
    result = adapter.adapt(*task_arrays(theta, 50, 31))
    adapted = load_parameters_into(working_copy(meta_model), result.parameters)
    states, actions, next_states = tensors(task_arrays(theta, 500, 32))
    with torch.no_grad():
        before = min(
            float(meta_model.model.loss(states, actions, next_states, latent))
            for latent in meta_model.latents
        )
        after = float(adapted.loss(states, actions, next_states, result.latent))
    assert after < 0.2 * before, (before, after)


def test_loaded_parameters_reproduce_the_adapted_loss(meta_model):
    adapter = MetaAdapter(meta_model)
    window = task_arrays(THETAS[1], 5, 41)
    result = adapter.adapt(*window)
    model = working_copy(meta_model)
    assert model is not meta_model.model
    load_parameters_into(model, result.parameters)
    with torch.no_grad():
        loss = float(model.loss(*tensors(window), result.latent))
    assert loss == pytest.approx(result.adapted_loss, rel=1e-5)
    with pytest.raises(KeyError):
        load_parameters_into(model, {})


def test_latent_only_adaptation_keeps_theta_star(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(adapt_weights=False, learning_rate=1e-2))
    result = adapter.adapt(*task_arrays(THETAS[0], 5, 51))
    for name, parameter in meta_model.model.named_parameters():
        assert torch.equal(result.parameters[name], parameter)
    assert not torch.equal(result.latent, meta_model.latent(result.condition_index))
    assert result.adapted_loss < float(result.losses[result.condition_index])


def test_zero_inner_steps_returns_the_chosen_condition_unchanged(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(inner_steps=0))
    result = adapter.adapt(*task_arrays(THETAS[3], 5, 61))
    assert torch.equal(result.latent, meta_model.latent(3))
    assert result.adapted_loss == pytest.approx(float(result.losses[3]), rel=1e-5)


def test_without_transitions_it_returns_theta_star_and_the_default_condition(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(default_condition=2))
    empty = (np.zeros((0, 4)), np.zeros((0, 2)), np.zeros((0, 4)))
    result = adapter.adapt(*empty)
    assert result.condition_index == 2 and result.transitions == 0
    torch.testing.assert_close(result.likelihoods, torch.full((4,), 0.25))
    assert torch.equal(result.latent, meta_model.latent(2))
    for name, parameter in meta_model.model.named_parameters():
        assert torch.equal(result.parameters[name], parameter)
    assert math.isnan(result.adapted_loss) and bool(torch.isnan(result.losses).all())
    assert bool(torch.isnan(adapter.condition_losses(*empty)).all())


def test_only_the_last_window_rows_count(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(window=5))
    old = task_arrays(THETAS[0], 20, 71)
    recent = task_arrays(THETAS[3], 5, 72)
    history = [np.concatenate([a, b]) for a, b in zip(old, recent, strict=True)]
    assert adapter.adapt(*history).condition_index == 3
    assert adapter.adapt(*history).transitions == 5
    one = [array[-1:] for array in history]
    assert adapter.adapt(*one).transitions == 1


def test_bad_shapes_and_configs_are_refused(meta_model):
    adapter = MetaAdapter(meta_model)
    states, actions, next_states = task_arrays(THETAS[0], 5, 81)
    with pytest.raises(ValueError):
        adapter.adapt(states[:, :3], actions, next_states)
    with pytest.raises(ValueError):
        adapter.adapt(states, actions[:4], next_states)
    with pytest.raises(ValueError):
        MetaAdapter(meta_model, AdaptationConfig(default_condition=4))
    for settings in ({"window": 0}, {"temperature": 0.0}, {"optimizer": "lbfgs"}):
        with pytest.raises(ValueError):
            AdaptationConfig(**settings)


def test_real_sizes_run_and_return_the_right_shapes():
    torch.manual_seed(0)
    model = ForwardModel(ForwardModelConfig(34, 12, latent_dim=10, hidden_sizes=(256, 256)))
    rng = np.random.default_rng(0)
    model.set_normalization(tuple(rng.normal(size=(50, width)) for width in (34, 12, 34)))
    meta_model = MetaModel(model.eval(), torch.randn(4, 10), ("a", "b", "c", "d"))
    adapter = MetaAdapter(meta_model, AdaptationConfig(inner_steps=10))
    states = torch.randn(5, 34)
    result = adapter.adapt(states, torch.randn(5, 12), states + 0.01 * torch.randn(5, 34))
    assert result.likelihoods.shape == (4,) and result.latent.shape == (10,)
    assert result.parameters["layers.0.weight"].shape == (256, 56)
    assert math.isfinite(result.adapted_loss)


@pytest.fixture(scope="module")
def condition_output_model() -> MetaModel:
    data = [task_arrays(theta, 2000, seed) for seed, theta in enumerate(THETAS)]
    config = ReptileConfig(
        outer_iterations=400,
        inner_steps=10,
        inner_batch_size=128,
        latent_dim=4,
        log_every=100,
        condition_outputs=True,
    )
    return meta_train(data, config, hidden_sizes=(32, 32))


def test_with_condition_outputs_the_right_task_is_picked_and_planned_with(
    condition_output_model,
):
    meta_model = condition_output_model
    assert meta_model.has_condition_outputs
    adapter = MetaAdapter(meta_model)
    model = working_copy(meta_model)
    for index, theta in enumerate(THETAS):
        window = task_arrays(theta, 5, 2000 + index)
        states, actions, next_states = tensors(window)
        losses = adapter.condition_losses(*window)
        assert int(torch.argmin(losses)) == index, (theta, losses)
        # The score is the shared-units error of the model the planner gets for condition i.
        pooled_std = meta_model.model.delta_std
        for i in range(len(THETAS)):
            load_parameters_into(
                model, dict(meta_model.model.named_parameters()), meta_model.delta_normalization(i)
            )
            with torch.no_grad():
                predicted = model(states, actions, meta_model.latents[i])
            error = ((predicted - next_states) / pooled_std).square().mean()
            torch.testing.assert_close(losses[i], error, rtol=1e-4, atol=1e-6)
        result = adapter.adapt(*window)
        assert result.condition_index == index
        expected_mean, expected_std = meta_model.delta_normalization(index)
        torch.testing.assert_close(result.delta_normalization[0], expected_mean)
        torch.testing.assert_close(result.delta_normalization[1], expected_std)
        load_parameters_into(model, result.parameters, result.delta_normalization)
        with torch.no_grad():
            adapted = float(model.loss(states, actions, next_states, result.latent))
        assert adapted == pytest.approx(result.adapted_loss, rel=1e-4)


def test_condition_outputs_fit_better_than_shared_ones_where_a_task_moves_little():
    """Two tasks, one moving ten times less: with its own output normalisation a small
    network predicts the quiet task's state changes better."""

    def arrays(scale: float, rows: int, seed: int) -> TransitionArrays:
        rng = np.random.default_rng(seed)
        states = rng.normal(size=(rows, 4))
        actions = rng.uniform(-1.0, 1.0, size=(rows, 2))
        rates = scale * (np.tanh(states @ STATE_MATRIX.T) + actions @ ACTION_MATRIX.T)
        next_states = states + DT * rates
        return TransitionArrays(*(a.astype(np.float32) for a in (states, actions, next_states)))

    data = [arrays(1.0, 3000, 0), arrays(0.1, 3000, 1)]
    states, actions, next_states = tensors(arrays(0.1, 1000, 2))
    errors = {}
    for outputs in (False, True):
        config = ReptileConfig(
            outer_iterations=1500,
            inner_steps=5,
            inner_batch_size=128,
            latent_dim=2,
            inner_learning_rate=3e-3,
            condition_outputs=outputs,
        )
        meta_model = meta_train(data, config, hidden_sizes=(16,))
        model = working_copy(meta_model)
        load_parameters_into(
            model, dict(meta_model.model.named_parameters()), meta_model.delta_normalization(1)
        )
        with torch.no_grad():
            predicted = model(states, actions, meta_model.latent(1))
        errors[outputs] = float(
            (predicted - next_states).square().mean() / (next_states - states).var()
        )
    assert errors[True] < 0.5 * errors[False], errors


def test_the_switching_filter_keeps_a_condition_until_the_evidence_persists(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(switch_probability=0.05))
    belief = torch.tensor([0.97, 0.01, 0.01, 0.01])
    mild = torch.tensor([0.2, 0.4, 0.2, 0.2])  # one window mildly for condition 1
    assert int(torch.argmax(adapter.filtered(mild, belief))) == 0
    strong = torch.tensor([0.01, 0.97, 0.01, 0.01])  # a change: condition 1 explains it all
    steps = 0
    while int(torch.argmax(belief)) != 1 and steps < 5:
        belief = adapter.filtered(strong, belief)
        steps += 1
    assert int(torch.argmax(belief)) == 1 and steps <= 2
    assert float(belief.sum()) == pytest.approx(1.0)
    # Without the filter the likelihoods are the window's own, as in the paper.
    assert torch.equal(MetaAdapter(meta_model).filtered(mild, belief), mild)
    # Scored on a longer window than the inner steps use: the memory covers both.
    longer = MetaAdapter(meta_model, AdaptationConfig(window=5, score_window=25))
    assert longer.memory == 25
    window = task_arrays(THETAS[2], 25, 77)
    assert longer.adapt(*window).condition_index == 2
    assert longer.adapt(*window).transitions == 5


# Settings, edge cases and the filter: behaviour a mutation run (docs/mutation-testing.md)
# found no test of.


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"window": 0}, r"adaptation.window must be in \[1, 10000\], got 0"),
        ({"window": 10**9}, r"adaptation.window must be in \[1, 10000\], got 1000000000"),
        ({"inner_steps": -1}, r"adaptation.inner_steps must be in \[0, 1000\], got -1"),
        ({"inner_steps": 1001}, r"adaptation.inner_steps must be in \[0, 1000\], got 1001"),
        ({"score_window": 10_001}, r"adaptation.score_window must be in \[1, 10000\]"),
        ({"switch_probability": 0.0}, r"switch_probability must be in \(0, 1\]"),
        ({"switch_probability": 1.5}, r"switch_probability must be in \(0, 1\]"),
        ({"score_window": 0}, r"adaptation.score_window must be in \[1, 10000\], got 0"),
        ({"learning_rate": 0.0}, "learning rates must be positive"),
        ({"latent_learning_rate": 0.0}, "learning rates must be positive"),
        ({"optimizer": "lbfgs"}, "optimizer must be 'adam' or 'sgd', got lbfgs"),
        ({"temperature": 0.0}, "temperature must be positive"),
    ],
)
def test_a_bad_adaptation_setting_is_refused_by_name(settings, message):
    with pytest.raises(ValueError, match=message):
        AdaptationConfig(**settings)


def test_the_smallest_valid_adaptation_settings_are_accepted(meta_model):
    smallest = AdaptationConfig(
        window=1,
        inner_steps=0,
        score_window=1,
        switch_probability=1.0,
        latent_learning_rate=0.5,
        optimizer="sgd",
    )
    result = MetaAdapter(meta_model, smallest).adapt(*task_arrays(THETAS[0], 3, 5))
    assert result.transitions == 1
    with pytest.raises(ValueError, match="default_condition 4 is not one of the 4 conditions"):
        MetaAdapter(meta_model, AdaptationConfig(default_condition=4))


def test_a_bad_window_names_the_array_and_the_row_counts(meta_model):
    adapter = MetaAdapter(meta_model)
    states, actions, next_states = task_arrays(THETAS[0], 5, 81)
    with pytest.raises(ValueError, match=r"^states must have shape \(T, 4\), got \(5, 3\)"):
        adapter.adapt(states[:, :3], actions, next_states)
    with pytest.raises(ValueError, match=r"^actions must have shape \(T, 2\), got \(2,\)"):
        adapter.adapt(states, actions[0], next_states)
    with pytest.raises(ValueError, match=r"^next_states must have shape \(T, 4\)"):
        adapter.adapt(states, actions, next_states[None])
    with pytest.raises(ValueError, match="the same number of rows; got 4, 5, 3"):
        adapter.adapt(states[:4], actions, next_states[:3])


def test_empty_one_dimensional_arrays_are_no_transitions(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(default_condition=1))
    result = adapter.adapt(np.zeros(0), np.zeros(0), np.zeros(0))
    assert result.transitions == 0 and result.condition_index == 1
    assert bool(torch.isnan(adapter.condition_losses(np.zeros(0), np.zeros(0), np.zeros(0))).all())


def test_without_transitions_the_result_names_the_default_condition(
    meta_model, condition_output_model
):
    empty = (np.zeros((0, 4)), np.zeros((0, 2)), np.zeros((0, 4)))
    result = MetaAdapter(meta_model, AdaptationConfig(default_condition=2)).adapt(*empty)
    assert result.condition_name == meta_model.condition_names[2]
    assert result.delta_normalization is None  # the shared one of θ*
    adapter = MetaAdapter(condition_output_model, AdaptationConfig(default_condition=1))
    result = adapter.adapt(*empty)
    mean, std = condition_output_model.delta_normalization(1)
    torch.testing.assert_close(result.delta_normalization[0], mean)
    torch.testing.assert_close(result.delta_normalization[1], std)


def test_one_transition_is_scored(meta_model):
    adapter = MetaAdapter(meta_model)
    states, actions, next_states = tensors(task_arrays(THETAS[2], 1, 9))
    losses = adapter.condition_losses(states, actions, next_states)
    with torch.no_grad():
        expected = torch.stack(
            [meta_model.model.loss(states, actions, next_states, c) for c in meta_model.latents]
        )
    torch.testing.assert_close(losses, expected)


def test_a_condition_whose_loss_is_nan_is_never_likely(meta_model):
    adapter = MetaAdapter(meta_model)
    likelihoods = adapter.likelihoods(torch.tensor([0.5, math.nan, 0.2, 0.3]))
    assert float(likelihoods[1]) == 0.0
    assert float(likelihoods.sum()) == pytest.approx(1.0)
    assert int(torch.argmax(likelihoods)) == 2


def test_the_switching_filter_is_the_hidden_markov_update(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(switch_probability=0.2))
    certain = torch.tensor([1.0, 0.0, 0.0, 0.0])
    # No evidence (uniform likelihoods): the belief relaxes towards uniform by p.
    torch.testing.assert_close(
        adapter.filtered(torch.full((4,), 0.25), certain), torch.tensor([0.85, 0.05, 0.05, 0.05])
    )
    likelihoods = torch.tensor([0.1, 0.6, 0.2, 0.1])
    predicted = torch.tensor([0.85, 0.05, 0.05, 0.05])
    expected = predicted * likelihoods / (predicted * likelihoods).sum()
    torch.testing.assert_close(adapter.filtered(likelihoods, certain), expected)
    # A window no condition explains at all leaves the likelihoods, never nan.
    torch.testing.assert_close(adapter.filtered(torch.zeros(4), certain), torch.zeros(4))


def test_adapt_filters_the_likelihoods_with_the_belief_it_is_given(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(switch_probability=0.05))
    window = task_arrays(THETAS[3], 5, 91)
    belief = torch.tensor([0.97, 0.01, 0.01, 0.01])
    result = adapter.adapt(*window, belief=belief)
    expected = adapter.filtered(adapter.likelihoods(result.losses), belief)
    torch.testing.assert_close(result.likelihoods, expected)
    assert not torch.allclose(result.likelihoods, adapter.adapt(*window).likelihoods)


def test_the_conditions_are_scored_on_the_score_window_and_adapted_on_the_last_k(meta_model):
    old = task_arrays(THETAS[0], 20, 101)
    recent = task_arrays(THETAS[3], 5, 102)
    history = [np.concatenate([a, b]) for a, b in zip(old, recent, strict=True)]
    longer = MetaAdapter(meta_model, AdaptationConfig(window=5, score_window=25))
    result = longer.adapt(*history)
    scored_on_25 = MetaAdapter(meta_model, AdaptationConfig(window=25)).condition_losses(*history)
    torch.testing.assert_close(result.losses, scored_on_25)
    assert result.condition_index == int(torch.argmin(scored_on_25))
    assert result.condition_index != 3  # what the last five rows alone pick
    assert result.transitions == 5


def test_latents_stored_in_double_are_used_in_single_precision(meta_model):
    double = MetaModel(meta_model.model, meta_model.latents.double(), meta_model.condition_names)
    window = task_arrays(THETAS[1], 5, 111)
    result = MetaAdapter(double).adapt(*window)
    reference = MetaAdapter(meta_model).adapt(*window)
    assert result.latent.dtype == torch.float32
    torch.testing.assert_close(result.losses, reference.losses)


def test_latent_only_adaptation_hands_back_theta_star_itself_not_a_copy(meta_model):
    adapter = MetaAdapter(meta_model, AdaptationConfig(adapt_weights=False))
    result = adapter.adapt(*task_arrays(THETAS[0], 5, 121))
    for name, parameter in meta_model.model.named_parameters():
        assert result.parameters[name].data_ptr() == parameter.data_ptr(), name
