"""The meta controller's adaptation reaches the MPC, and the adapter tells slippery
ground from the other conditions, in an episode and on recorded windows."""

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from drake_metaloco.blocks.controllers.meta_adapter import META_MODEL_FILE, resolve_meta_model
from drake_metaloco.learning.dataset import TransitionDataset
from drake_metaloco.learning.meta.adaptation import AdaptationConfig, MetaAdapter
from drake_metaloco.learning.models.meta_model import MetaModel

META = "meta:four_conditions"
#: θ* as meta-trained, planning with the default condition's latent: adaptation off.
NOT_ADAPTED = f"{META}?inner_steps=0&choose_condition=false"
EXPERTS = Path(__file__).resolve().parents[2] / "models" / "learned" / "experts"


def test_an_episode_with_adaptation_differs_from_one_without(episode):
    adapted, _ = episode("slippery", META, duration_s=1.0)
    fixed, _ = episode("slippery", NOT_ADAPTED, duration_s=1.0)
    assert not adapted.fell and not fixed.fell
    # The first step is planned before any transition is seen: the same in both.
    np.testing.assert_array_equal(adapted.actions[0], fixed.actions[0])
    assert np.abs(adapted.actions - fixed.actions).max() > 0.05


def test_the_mpc_plans_with_the_weights_the_adapter_found_a_step_before(build):
    runner = build("slippery", META)
    controller = runner.systems.controller
    theta_star = {
        n: p.detach().clone() for n, p in controller.adapter.meta_model.model.named_parameters()
    }
    steps = []

    def record(step, root_context):
        adapter_context = controller.adapter.GetMyContextFromRoot(root_context)
        result = controller.adapter.GetOutputPort("adapted_model").Eval(adapter_context)
        planned = {n: p.detach().clone() for n, p in controller.mpc.model.named_parameters()}
        steps.append((result, planned))

    runner.run(duration_s=0.3, step_callback=record)
    adapted_steps = 0
    for (result, _), (_, planned) in zip(steps, steps[1:], strict=False):
        for name, weights in planned.items():
            assert torch.equal(weights, result.parameters[name]), name
        adapted_steps += any(not torch.equal(planned[n], theta_star[n]) for n in planned)
    assert adapted_steps >= len(steps) - 3  # from the third step on: not θ*


def test_without_condition_choice_the_mpc_plans_for_the_default_condition(build):
    # inner_steps=0 in both: only the condition choice differs.
    conditions = {}
    actions = {}
    for choose in ("true", "false"):
        runner = build("slippery", f"{META}?inner_steps=0&choose_condition={choose}")
        adapter = runner.systems.controller.adapter
        chosen = []

        def record(step, root_context, adapter=adapter, chosen=chosen):
            result = adapter.GetOutputPort("adapted_model").Eval(
                adapter.GetMyContextFromRoot(root_context)
            )
            chosen.append(result.condition_name)

        log = runner.run(duration_s=1.0, step_callback=record)
        conditions[choose], actions[choose] = Counter(chosen[2:]), log.actions
    assert conditions["false"] == {"default": 49}
    assert conditions["true"].most_common(1)[0][0] == "slippery"
    assert np.abs(actions["true"] - actions["false"]).max() > 0.05


@pytest.mark.parametrize(
    ("scenario", "most_likely", "share"),
    [("slippery", "slippery", 0.9), ("default", "default", 0.6)],
)
def test_in_an_episode_the_adapter_finds_the_ground_it_walks_on(
    episode, scenario, most_likely, share
):
    log, _ = episode(scenario, META, duration_s=2.0)
    shares = log.extras["most_likely_condition_share"]
    assert max(shares, key=shares.get) == most_likely
    assert shares[most_likely] >= share, shares


@pytest.fixture(scope="module")
def meta_adapter():
    directory = resolve_meta_model("four_conditions")
    meta_model = MetaModel.load(directory / META_MODEL_FILE)
    settings = json.loads((directory / "meta.json").read_text())["adaptation"]
    return MetaAdapter(meta_model, AdaptationConfig(**settings))


@pytest.mark.parametrize("condition", ["slippery", "default", "damaged_motor", "lateral_force"])
def test_on_recorded_windows_the_adapter_picks_the_condition_they_were_recorded_in(
    meta_adapter, condition
):
    path = EXPERTS / condition / "dataset.npz"
    if not path.is_file():
        pytest.skip(f"no recorded transitions at {path}")
    dataset = TransitionDataset.load(path)
    heldout = [i for i in range(dataset.num_episodes) if dataset.is_heldout(i)]
    recorded = dataset.episode(heldout[-1])  # a 10 s episode of that condition's expert
    window = meta_adapter.config.window
    picked = Counter(
        meta_adapter.adapt(*(part[start : start + window] for part in recorded)).condition_name
        for start in range(0, recorded.num_transitions - window + 1, window)
    )
    assert picked.most_common(1)[0][0] == condition
    assert picked[condition] >= 0.8 * sum(picked.values()), picked
