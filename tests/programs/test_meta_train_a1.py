"""Meta-training on another robot: the A1's tiny experts (made by their recipes) give an
A1 meta-model, which runs on the A1 only; experts of two robots are refused by name."""

import json
import shutil

import numpy as np
import pytest

from drake_metaloco.blocks.controllers import ControllerError, make_controller
from drake_metaloco.blocks.controllers.meta_adapter import MetaController
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning.dataset import TransitionDataset
from drake_metaloco.learning.meta.reptile import ReptileConfig
from drake_metaloco.programs import meta_conditions, meta_train, train
from drake_metaloco.programs.meta_train import MetaTrainingError, run_meta_training
from drake_metaloco.robots import robot_description
from drake_metaloco.scenario import load_scenario

A1 = robot_description("a1")
TINY_REPTILE = ReptileConfig(outer_iterations=2, inner_steps=1, inner_batch_size=32)
A1_EXPERTS = ("a1", "a1_slippery", "a1_damaged_motor")


@pytest.fixture
def experts(tiny_a1_models):
    """The tiny A1 experts' directories by name."""
    return {name: tiny_a1_models / "experts" / name for name in A1_EXPERTS}


@pytest.fixture
def spotmicro_expert(experts, tmp_path):
    """A copy of the tiny A1 expert whose expert.json has no `robot`: a SpotMicro expert,
    as every expert trained before there was a second robot."""
    copy = tmp_path / "old_expert"
    shutil.copytree(experts["a1"], copy)
    settings = json.loads((copy / "expert.json").read_text())
    del settings["robot"]
    (copy / "expert.json").write_text(json.dumps(settings))
    return copy


def test_the_fine_tuned_a1_experts_start_from_the_a1_expert_and_its_data(experts):
    first = TransitionDataset.load(experts["a1"] / "dataset.npz")
    for name in ("a1_slippery", "a1_damaged_motor"):
        settings = json.loads((experts[name] / "expert.json").read_text())
        assert settings["robot"] == "a1"
        config = settings["training"]["config"]
        assert (config["condition"], config["init_from"], config["init_data"]) == (name, "a1", True)
        dataset = TransitionDataset.load(experts[name] / "dataset.npz")
        # Its own two episodes (one random, one MPC) after the A1 expert's.
        assert dataset.episode_lengths[: first.num_episodes] == first.episode_lengths
        assert dataset.num_episodes == first.num_episodes + 2


def test_the_a1_meta_model_is_of_the_a1_and_runs_an_a1_episode(tiny_a1_models, experts):
    out = tiny_a1_models / "meta" / "a1_three_conditions"
    settings = json.loads((out / "meta.json").read_text())
    assert settings["robot"] == "a1"
    assert settings["provenance"]["recipe"]["experts"] == list(A1_EXPERTS)
    assert list(settings["condition_nominal_joint_positions"]) == list(A1_EXPERTS)
    # The recipe's planner_options (iterations: 3) over the first expert's planner.
    assert settings["mpc"]["planner_options"] == {"population": 16, "iterations": 3, "horizon": 2}
    controller = make_controller(f"meta:{out}", robot=A1)
    assert isinstance(controller, MetaController) and controller.robot is A1
    log = EpisodeRunner(MakeScenarioDiagram(load_scenario("a1_sequence"), controller)).run(
        duration_s=0.2, seed=1, stop_on_fall=False
    )
    assert log.actions.shape == (10, A1.num_joints)
    likelihoods = log.extras["condition_likelihoods"]
    assert likelihoods.shape == (10, 3) and np.allclose(likelihoods.sum(axis=1), 1.0)


def test_the_a1_meta_model_is_refused_on_the_spotmicro_by_name(tiny_a1_models):
    out = tiny_a1_models / "meta" / "a1_three_conditions"
    with pytest.raises(ControllerError, match=f"cannot load meta-trained model '{out}'") as error:
        make_controller(f"meta:{out}")  # the default robot
    assert "a model of the a1 robot" in str(error.value)
    assert "robot is the spotmicro" in str(error.value)


def test_experts_of_two_robots_are_refused_naming_each_and_its_robot(
    experts, spotmicro_expert, tmp_path, capsys
):
    names = [str(experts["a1"]), str(spotmicro_expert)]
    with pytest.raises(MetaTrainingError) as error:
        run_meta_training(names, tmp_path / "mixed", TINY_REPTILE, progress=False)
    message = str(error.value)
    assert f"{names[0]}: a1" in message and f"{names[1]}: spotmicro" in message
    assert "different robots" in message
    assert not (tmp_path / "mixed").exists()
    # The command: exit 2, the same line, nothing written.
    argv = ["--set", f"experts=[{names[0]}, {names[1]}]", "--out", str(tmp_path / "cli")]
    assert meta_train.main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "cli").exists()


def test_mirror_uses_the_robots_mirror(experts, tmp_path, monkeypatch):
    """A1 data mirrored by the A1's mirror: flat ground doubled, the blocked motor's
    mirror image a condition of its own."""
    robots = []
    for name in ("observation_mirror", "action_mirror"):
        original = getattr(meta_conditions, name)

        def spy(robot=None, original=original):
            robots.append(robot)
            return original(robot)

        monkeypatch.setattr(meta_conditions, name, spy)
    chosen = [str(experts["a1"]), str(experts["a1_damaged_motor"])]
    out = tmp_path / "mirrored"
    run_meta_training(chosen, out, TINY_REPTILE, mirror=True, progress=False)
    assert robots and all(robot is A1 for robot in robots)
    settings = json.loads((out / "meta.json").read_text())
    transitions = settings["provenance"]["transitions"]
    flat = len(TransitionDataset.load(experts["a1"] / "dataset.npz"))
    blocked = len(TransitionDataset.load(experts["a1_damaged_motor"] / "dataset.npz"))
    assert transitions == {
        chosen[0]: 2 * flat,  # its own mirror image: doubled
        chosen[1]: blocked,
        chosen[1] + "_mirrored": blocked,  # the front-left motor blocked
    }
    assert settings["robot"] == "a1"
    make_controller(f"meta:{out}", robot=A1)


def test_the_pooled_a1_model_is_an_a1_expert(experts, tmp_path):
    out = tmp_path / "pooled"
    chosen = f"experts=[{experts['a1']}, {experts['a1_slippery']}]"
    argv = ["--set", chosen, "--set", "pooled=true", "--set", "pooled_epochs=1"]
    assert meta_train.main([*argv, "--out", str(out)]) == 0
    assert json.loads((out / "expert.json").read_text())["robot"] == "a1"
    controller = make_controller(f"expert:{out}", robot=A1)
    EpisodeRunner(MakeScenarioDiagram(load_scenario("a1"), controller)).run(duration_s=0.04)
    with pytest.raises(ControllerError, match="a model of the a1 robot"):
        make_controller(f"expert:{out}")


def test_an_a1_expert_is_not_fine_tuned_from_a_spotmicro_one(spotmicro_expert, tmp_path, capsys):
    argv = ["--set", "condition=a1_slippery", "--set", f"init_from={spotmicro_expert}"]
    assert train.main([*argv, "--out", str(tmp_path / "tuned")]) == 2
    error = capsys.readouterr().err
    assert f"--init-from {spotmicro_expert}" in error and "a model of the spotmicro robot" in error
    assert not (tmp_path / "tuned").exists()
