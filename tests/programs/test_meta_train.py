"""Meta-training end to end on tiny data, and the meta-adapter block in a diagram."""

import csv
import json
import math
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from drake_metaloco.blocks.controllers import ControllerError, make_controller
from drake_metaloco.blocks.controllers.meta_adapter import MetaController
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning import MetaModel
from drake_metaloco.learning.meta.reptile import ReptileConfig
from drake_metaloco.programs.meta_train import MetaTrainingError, main, run_meta_training
from drake_metaloco.programs.train import train
from drake_metaloco.programs.train_recipe import TrainingConfig, default_mpc_config
from drake_metaloco.scenario import load_scenario

TINY_MPC = default_mpc_config("cem")
TINY_MPC.planner_options = {"population": 16, "iterations": 1, "horizon": 2}


@pytest.fixture(scope="module")
def tiny_experts(tmp_path_factory):
    """Two tiny experts (default and slippery) trained by the training code."""
    root = tmp_path_factory.mktemp("experts")
    for condition in ("default", "slippery"):
        config = TrainingConfig(
            condition=condition,
            episodes=1,
            random_episodes=2,
            episode_duration_s=0.4,
            epochs_per_episode=1,
            batch_size=32,
            mpc=TINY_MPC,
        )
        train(config, root / condition, progress=False)
    return root


@pytest.fixture(scope="module")
def tiny_meta_model(tiny_experts, tmp_path_factory):
    out = tmp_path_factory.mktemp("meta") / "two"
    run_meta_training(
        [str(tiny_experts / "default"), str(tiny_experts / "slippery")],
        out,
        ReptileConfig(outer_iterations=20, inner_steps=2, inner_batch_size=32, log_every=5),
        progress=False,
    )
    return out


def test_meta_training_writes_a_model_with_its_provenance_and_its_log(
    tiny_meta_model, tiny_experts
):
    from drake_metaloco.learning.dataset import TransitionDataset

    experts = [str(tiny_experts / "default"), str(tiny_experts / "slippery")]
    provenance = json.loads((tiny_meta_model / "meta.json").read_text())["provenance"]
    assert re.fullmatch("[0-9a-f]{40}", provenance["git_commit"])  # a commit, not "unknown"
    assert provenance["recipe"]["reptile"]["outer_iterations"] == 20
    # Each condition's data: all of its expert's transitions (none told of a loss).
    assert provenance["transitions"] == {
        expert: len(TransitionDataset.load(Path(expert) / "dataset.npz")) for expert in experts
    }
    # The log: a row every log_every (5) outer iterations, each condition's mean inner
    # loss in its own column, as the learning curve plots it.
    with (tiny_meta_model / "meta_training_log.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert [int(row["iteration"]) for row in rows] == [5, 10, 15, 20]
    assert list(rows[0]) == ["iteration", "meta_step", *experts]
    losses = [float(row[expert]) for row in rows for expert in experts if row[expert]]
    assert losses and all(math.isfinite(loss) and loss > 0 for loss in losses)
    assert (tiny_meta_model / "meta_learning_curve.png").stat().st_size > 0


def test_planner_options_are_merged_over_the_experts_and_checked(tiny_experts, tmp_path):
    experts = [str(tiny_experts / "default"), str(tiny_experts / "slippery")]
    tiny = ReptileConfig(outer_iterations=2, inner_steps=1, inner_batch_size=32)
    run_meta_training(experts, tmp_path / "fast", tiny, planner_options={"population": 8})
    settings = json.loads((tmp_path / "fast" / "meta.json").read_text())
    assert settings["mpc"]["planner_options"] == {"population": 8, "iterations": 1, "horizon": 2}
    assert settings["provenance"]["recipe"]["planner_options"] == {"population": 8}
    with pytest.raises(MetaTrainingError, match="invalid planner_options"):
        run_meta_training(experts, tmp_path / "bad", tiny, planner_options={"horizon": -1})
    assert not (tmp_path / "bad").exists()


def test_adapter_options_reach_the_meta_controller_and_bad_ones_exit_2(
    tiny_experts, tmp_path, capsys
):
    experts = f"experts=[{tiny_experts / 'default'}, {tiny_experts / 'slippery'}]"
    tiny = [
        "--set",
        experts,
        "--set",
        "reptile.outer_iterations=2",
        "--set",
        "reptile.inner_steps=1",
    ]
    out = tmp_path / "slow_adapter"
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text("adaptation: {learning_rate: 0.0001, inner_steps: 3}\n")
    assert main(["--recipe", str(recipe), *tiny, "--out", str(out)]) == 0
    settings = json.loads((out / "meta.json").read_text())
    assert settings["adaptation"]["learning_rate"] == 1e-4
    assert settings["adaptation"]["inner_steps"] == 3
    assert settings["provenance"]["recipe"]["adaptation"]["inner_steps"] == 3
    assert (out / "recipe.yaml").is_file()
    controller = make_controller(f"meta:{out}")
    assert controller.adapter.config.learning_rate == 1e-4
    for bad, message in [
        (
            "adaptation.learning_rte=0.1",
            "unknown adaptation setting(s) learning_rte; valid: window",
        ),
        ("adaptation.learning_rate=-1", "adaptation: learning rates must be positive"),
        ("adaptation=[1]", "adaptation must be a mapping"),
        ("reptile.inner_lr=0.1", "unknown reptile setting(s) inner_lr"),
        ("iterations=5", "unknown recipe setting(s) iterations; valid: experts"),
    ]:
        target = tmp_path / "bad"
        assert main([*tiny, "--set", bad, "--out", str(target)]) == 2
        assert message in capsys.readouterr().err
        assert not target.exists()


def test_meta_training_refuses_unknown_experts(tmp_path):
    with pytest.raises(MetaTrainingError, match="no expert 'atlantis'"):
        run_meta_training(["atlantis"], tmp_path, ReptileConfig(outer_iterations=1))


def test_meta_controller_runs_in_a_diagram_and_its_likelihoods_sum_to_one(tiny_meta_model):
    controller = make_controller(f"meta:{tiny_meta_model}")
    assert isinstance(controller, MetaController)
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("sequence"), controller))
    seen = []

    def record(step, root_context):
        port = controller.GetOutputPort("condition_likelihoods")
        seen.append(port.Eval(controller.GetMyContextFromRoot(root_context)).copy())

    log = runner.run(duration_s=0.2, seed=1, step_callback=record)
    likelihoods = np.array(seen)
    assert likelihoods.shape[1] == 2
    assert np.allclose(likelihoods.sum(axis=1), 1.0)
    assert log.extras["condition_likelihoods"].shape == (len(log.actions), 2)
    # One adaptation per control step, at its boundary; the likelihoods logged are what
    # the port gave the step after (the MPC plans with them then).
    root_context = runner.simulator.get_context()
    adapter = controller.adapter
    step_log = adapter.step_log(adapter.GetMyContextFromRoot(root_context))
    times_s, logged, adapter_ms = zip(*step_log, strict=True)
    np.testing.assert_allclose(times_s, log.times_s[:-1])
    np.testing.assert_array_equal(log.extras["condition_likelihoods"], logged)
    np.testing.assert_array_equal(likelihoods[1:], logged)
    # Each step's adaptation and plan timed on its own, in milliseconds, within the
    # episode's wall time; the medians the metrics report are of those.
    mpc_ms = controller.mpc.step_times_ms(controller.mpc.GetMyContextFromRoot(root_context))
    assert len(adapter_ms) == len(mpc_ms) == len(log.actions)
    assert log.extras["adapter_step_ms_median"] == np.median(adapter_ms)
    assert log.extras["mpc_step_ms_median"] == np.median(mpc_ms)
    assert sum(adapter_ms) + sum(mpc_ms) <= log.wall_time_s * 1e3


def test_meta_episode_depends_only_on_its_seed(tiny_meta_model):
    controller = make_controller(f"meta:{tiny_meta_model}")
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), controller))
    first, again = (runner.run(duration_s=0.16, seed=2) for _ in range(2))
    assert np.array_equal(first.actions, again.actions)
    assert np.array_equal(
        first.extras["condition_likelihoods"], again.extras["condition_likelihoods"]
    )


def test_simulate_with_a_meta_model_writes_the_condition_estimates_beside_its_metrics(
    tiny_meta_model, tiny_experts, tmp_path, capsys
):
    from drake_metaloco.programs import simulate

    metrics_path = tmp_path / "run.json"
    argv = ["--scenario", "slippery", "--controller", f"meta:{tiny_meta_model}"]
    argv += ["--duration", "0.2", "--no-replay", "--metrics-json", str(metrics_path)]
    assert simulate.main(argv) == 0
    metrics = json.loads(metrics_path.read_text())
    names = metrics["condition_names"]
    assert names == [str(tiny_experts / "default"), str(tiny_experts / "slippery")]
    assert metrics["condition_estimates_csv"] == str(tmp_path / "run.conditions.csv")
    with (tmp_path / "run.conditions.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert list(rows[0]) == ["time_s", *(f"likelihood_{name}" for name in names), "most_likely"]
    # A row per control step, at its time; each step's likelihoods sum to one and name
    # the most likely condition.
    assert [float(row["time_s"]) for row in rows] == pytest.approx([0.02 * k for k in range(10)])
    for row in rows:
        likelihoods = {name: float(row[f"likelihood_{name}"]) for name in names}
        assert sum(likelihoods.values()) == pytest.approx(1.0, abs=1e-5)
        assert likelihoods[row["most_likely"]] == max(likelihoods.values())
    # The metrics' shares are those of the series: over the conditions, summing to one.
    counted = Counter(row["most_likely"] for row in rows)
    assert metrics["most_likely_condition_share"] == {
        name: pytest.approx(counted[name] / len(rows)) for name in names
    }
    # The printed MPC step time is the metrics'.
    assert f"MPC step median {metrics['mpc_step_ms_median']:.1f} ms" in capsys.readouterr().out


def test_unknown_meta_model_names_the_choices():
    with pytest.raises(ControllerError, match="no meta-trained model 'nothing'"):
        make_controller("meta:nothing")


def test_the_recorded_recipe_remakes_the_model(tiny_experts, tmp_path):
    experts = f"experts=[{tiny_experts / 'default'}, {tiny_experts / 'slippery'}]"
    out = tmp_path / "fitted"
    fit = ["reptile.joint_fit_steps=3", "reptile.joint_fit_learning_rate=0.001"]
    sets = [experts, "reptile.outer_iterations=2", *fit, "reptile.fit_learning_rate_decay=linear"]
    assert main([item for s in sets for item in ("--set", s)] + ["--out", str(out)]) == 0
    provenance = json.loads((out / "meta.json").read_text())["provenance"]
    assert provenance["recipe"]["reptile"]["joint_fit_steps"] == 3
    assert provenance["recipe"]["reptile"]["fit_learning_rate_decay"] == "linear"
    assert provenance["command"] == (
        f"python -m drake_metaloco.meta_train --recipe {out / 'recipe.yaml'} --out {out}"
    )
    again = tmp_path / "again"
    assert main(["--recipe", str(out / "recipe.yaml"), "--out", str(again)]) == 0
    first = MetaModel.load(out / "meta_model.pt")
    second = MetaModel.load(again / "meta_model.pt")
    torch.testing.assert_close(first.latents, second.latents)
    assert (again / "recipe.yaml").read_text() == (out / "recipe.yaml").read_text()


@pytest.fixture(scope="module")
def tiny_three_leg_meta_model(tiny_experts, tmp_path_factory):
    """A tiny meta model of the default expert and a front-right amputation expert with
    its stance, meta-trained with the mirror images (the front-left condition)."""
    from drake_metaloco.programs.stance import optimize_three_leg_stance

    root = tmp_path_factory.mktemp("three_legs")
    mpc = default_mpc_config(
        "cem",
        nominal_joint_positions=optimize_three_leg_stance("front_right").joint_positions,
    )
    mpc.planner_options = dict(TINY_MPC.planner_options)
    config = TrainingConfig(
        condition="amputation",
        episodes=1,
        random_episodes=2,
        episode_duration_s=0.4,
        epochs_per_episode=1,
        batch_size=32,
        mpc=mpc,
    )
    train(config, root / "amputation", progress=False)
    out = root / "meta"
    run_meta_training(
        [str(tiny_experts / "default"), str(root / "amputation")],
        out,
        ReptileConfig(outer_iterations=10, inner_steps=2, inner_batch_size=32, log_every=5),
        mirror=True,
        progress=False,
    )
    return out, mpc


def test_mirror_adds_the_mirrored_conditions_with_their_stances(
    tiny_three_leg_meta_model, tiny_experts
):
    from drake_metaloco import robot
    from drake_metaloco.learning.dataset import TransitionDataset

    out, mpc = tiny_three_leg_meta_model
    settings = json.loads((out / "meta.json").read_text())
    centers = settings["condition_nominal_joint_positions"]
    default_name, amputation_name, mirrored_name = centers
    assert mirrored_name == amputation_name + "_mirrored"
    assert centers[default_name] is None
    np.testing.assert_allclose(centers[amputation_name], mpc.nominal_joint_positions)
    np.testing.assert_allclose(
        centers[mirrored_name], robot.mirrored_joint_positions(mpc.nominal_joint_positions)
    )
    transitions = settings["provenance"]["transitions"]
    default_data = TransitionDataset.load(tiny_experts / "default" / "dataset.npz")
    assert transitions[default_name] == 2 * len(default_data)  # flat ground: doubled
    assert transitions[mirrored_name] == transitions[amputation_name]
    assert settings["provenance"]["recipe"]["mirror"] is True


def test_meta_mpc_plans_in_the_box_of_the_chosen_condition(tiny_three_leg_meta_model):
    out, _ = tiny_three_leg_meta_model
    controller = make_controller(f"meta:{out}")
    limits = controller.mpc.condition_action_limits()
    assert len(limits) == 3 and not np.allclose(limits[1][0], limits[2][0])
    scenario = load_scenario("amputation")
    log = EpisodeRunner(MakeScenarioDiagram(scenario, controller)).run(
        duration_s=0.4, seed=3, stop_on_fall=False
    )
    chosen = log.extras["condition_likelihoods"].argmax(axis=1)
    # The MPC at step k plans with the adapter's result of step k - 1 (simultaneous updates).
    for step in range(2, len(log.actions)):
        lower, upper = limits[chosen[step - 1]]
        assert np.all(log.actions[step] >= lower - 1e-6), step
        assert np.all(log.actions[step] <= upper + 1e-6), step


def test_adaptation_can_be_switched_off_from_the_controller_spec(tiny_meta_model):
    controller = make_controller(f"meta:{tiny_meta_model}?inner_steps=0&choose_condition=false")
    assert controller.adapter.config.inner_steps == 0
    assert controller.adapter.config.choose_condition is False
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("slippery"), controller))
    planned_for = []

    def record(step, root_context):
        adapter_context = controller.adapter.GetMyContextFromRoot(root_context)
        result = controller.adapter.GetOutputPort("adapted_model").Eval(adapter_context)
        planned_for.append(result.condition_name)

    log = runner.run(duration_s=0.2, seed=1, step_callback=record)
    # Every step plans for the default condition (the first); the likelihoods are still
    # reported: a share of the steps for each condition, summing to one.
    names = controller.adapter.condition_names
    assert planned_for == [names[0]] * len(log.times_s)
    shares = log.extras["most_likely_condition_share"]
    assert list(shares) == list(names) and sum(shares.values()) == pytest.approx(1.0)
    for bad, message in (("bogus=1", "bogus"), ("inner_steps=many", "needs an integer")):
        with pytest.raises(ControllerError, match=message):
            make_controller(f"meta:{tiny_meta_model}?{bad}")


def test_pooled_training_writes_an_expert_of_all_conditions(tiny_experts, tmp_path):
    out = tmp_path / "pooled"
    experts = f"experts=[{tiny_experts / 'default'}, {tiny_experts / 'slippery'}]"
    argv = ["--set", experts, "--set", "pooled=true", "--set", "pooled_epochs=2"]
    assert main([*argv, "--out", str(out)]) == 0
    expert = json.loads((out / "expert.json").read_text())
    assert len(expert["training"]["transitions"]) == 2
    assert expert["training"]["recipe"]["pooled"] is True
    controller = make_controller(f"expert:{out}")
    assert controller.model.config.latent_dim == 0
    EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), controller)).run(duration_s=0.1)


def test_an_expert_told_of_a_loss_gives_its_condition_the_walk_after_the_loss(tmp_path):
    from drake_metaloco.blocks.perturbations.amputation import random_loss_step
    from drake_metaloco.learning.dataset import TransitionDataset
    from drake_metaloco.programs.meta_conditions import transitions_after_the_loss

    seeds = [200000, 200001, 200002]
    (tmp_path / "expert.json").write_text(
        json.dumps({"training": {"config": {"condition": "leg_loss_front_right"}}})
    )
    (tmp_path / "training_log.csv").write_text(
        "episode,seed\n" + "".join(f"{i},{s}\n" for i, s in enumerate(seeds))
    )
    dataset = TransitionDataset(34, 12)
    dataset.add_episode(np.zeros((501, 34)), np.zeros((500, 12)))  # fine-tuned from: whole
    steps = [random_loss_step([1.0, 7.0], seed) for seed in seeds]
    for index, step in enumerate(steps):
        length = 500 if index < 2 else step - 1  # the last one fell before its loss
        states = np.arange(length + 1, dtype=float)[:, None] * np.ones((1, 34))
        dataset.add_episode(states, np.zeros((length, 12)))
    after = transitions_after_the_loss(dataset, tmp_path)
    assert after.episode_lengths == [500, 500 - steps[0], 500 - steps[1]]
    assert after.episode(1).states[0, 0] == steps[0]  # begins at the loss step
