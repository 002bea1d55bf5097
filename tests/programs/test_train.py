"""The MPC block in a diagram, and the training command end to end."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from drake_metaloco import robot
from drake_metaloco.blocks.controllers import ControllerError, make_controller
from drake_metaloco.blocks.controllers.mpc import MpcController
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig
from drake_metaloco.programs.train import train
from drake_metaloco.programs.train_recipe import TrainingConfig, TrainingError, default_mpc_config
from drake_metaloco.scenario import load_scenario

TINY_MPC = default_mpc_config("cem")
TINY_MPC.planner_options = {"population": 20, "iterations": 2, "horizon": 3}


def tiny_config(**overrides) -> TrainingConfig:
    values = dict(
        condition="default",
        episodes=2,
        random_episodes=2,
        episode_duration_s=0.3,
        epochs_per_episode=1,
        batch_size=64,
        mpc=TINY_MPC,
    )
    return TrainingConfig(**(values | overrides))


def tiny_recipe(tmp_path, *, episodes: int, duration_s: float):
    """A recipe file of one random episode and `episodes` MPC episodes of a tiny planner."""
    recipe = tmp_path / "tiny.yaml"
    recipe.write_text(
        f"episodes: {episodes}\nrandom_episodes: 1\nepisode_duration_s: {duration_s}\n"
        "epochs_per_episode: 1\n"
        "mpc: {planner_options: {population: 8, iterations: 1, horizon: 2}}\n"
    )
    return recipe


def untrained_model() -> ForwardModel:
    model = ForwardModel(ForwardModelConfig(state_dim=34, action_dim=12))
    states = np.random.default_rng(0).normal(size=(50, 34))
    actions = np.tile(robot.nominal_joint_positions(), (50, 1))
    model.set_normalization((states, actions, states + 0.01))
    return model


def test_mpc_block_runs_in_a_diagram_and_respects_the_joint_box():
    controller = MpcController(untrained_model(), TINY_MPC)
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), controller))
    log = runner.run(duration_s=0.2, seed=0)
    assert log.actions.shape == (10, 12)
    assert np.all(log.actions >= robot.action_lower_limits() - 1e-5)
    assert np.all(log.actions <= robot.action_upper_limits() + 1e-5)
    assert np.max(np.abs(np.diff(log.actions, axis=0))) / 0.02 <= robot.VELOCITY_LIMIT + 1e-3
    assert log.extras["mpc_model_evaluations_per_step"] == 20 * 2 * 3


def test_the_mpc_step_time_is_each_plan_of_this_episode_in_milliseconds():
    controller = MpcController(untrained_model(), TINY_MPC)
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), controller))
    for duration_s, steps in ((0.2, 10), (0.1, 5)):  # the second episode: its own times only
        log = runner.run(duration_s=duration_s, seed=0)
        context = controller.GetMyContextFromRoot(runner.simulator.get_context())
        step_ms = controller.step_times_ms(context)
        assert len(step_ms) == len(log.actions) == steps
        assert log.extras["mpc_step_ms_median"] == np.median(step_ms)
        # Milliseconds of planning: within the episode's wall time, and a fair part of it
        # (planning is the slow part of a step).
        assert 0.1 * log.wall_time_s * 1e3 < sum(step_ms) <= log.wall_time_s * 1e3


def test_a_wider_action_box_reaches_further_but_stays_inside_the_joint_limits():
    wide = default_mpc_config("cem", action_half_range=(0.3, 0.5, 0.5))
    wide.planner_options = dict(TINY_MPC.planner_options)
    lower, upper = (
        robot.action_lower_limits((0.3, 0.5, 0.5)),
        robot.action_upper_limits((0.3, 0.5, 0.5)),
    )
    # The knee's upper joint limit (0.1 rad) is not reached; every box stays inside it.
    assert np.all(lower >= robot.joint_position_lower_limits())
    assert np.all(upper <= robot.joint_position_upper_limits())
    assert np.all(upper - lower > robot.action_upper_limits() - robot.action_lower_limits())
    runner = EpisodeRunner(
        MakeScenarioDiagram(load_scenario("default"), MpcController(untrained_model(), wide))
    )
    actions = runner.run(duration_s=0.6, seed=0).actions
    assert np.all(actions >= lower - 1e-5) and np.all(actions <= upper + 1e-5)
    assert np.any(actions > robot.action_upper_limits() + 1e-3) or np.any(
        actions < robot.action_lower_limits() - 1e-3
    )
    with pytest.raises(TrainingError, match="3 positive numbers"):
        default_mpc_config("cem", action_half_range=(0.3, -0.5, 0.5))


def test_mpc_episode_depends_only_on_its_seed():
    controller = MpcController(untrained_model(), TINY_MPC)
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), controller))
    first, again = (runner.run(duration_s=0.2, seed=4) for _ in range(2))
    other = runner.run(duration_s=0.2, seed=5)
    assert np.array_equal(first.actions, again.actions)
    assert not np.array_equal(first.actions, other.actions)


def test_training_runs_end_to_end_and_resume_continues_exactly(tmp_path):
    torch.manual_seed(0)
    straight = train(tiny_config(), tmp_path / "straight", progress=False)
    assert [row["controller"] for row in straight.rows] == ["random"] * 2 + ["mpc"] * 2
    # The planning time is logged for the MPC's episodes, none for the random ones.
    assert [row["mpc_step_ms_median"] is None for row in straight.rows] == [True] * 2 + [False] * 2
    for name in [
        "model.pt",
        "expert.json",
        "training_log.csv",
        "dataset.npz",
        "learning_curve.png",
        "checkpoint.pt",
    ]:
        assert (tmp_path / "straight" / name).is_file()

    # Stopped after three episodes, then resumed and extended to the straight run's four.
    interrupted = train(tiny_config(episodes=1), tmp_path / "resumed", progress=False)
    assert interrupted.next_episode == 3
    resumed = train(tiny_config(), tmp_path / "resumed", resume=True, progress=False)
    assert resumed.next_episode == 4
    for mine, theirs in zip(resumed.rows, straight.rows, strict=True):
        assert mine["distance_m"] == theirs["distance_m"]
        assert mine["train_loss"] == pytest.approx(theirs["train_loss"], nan_ok=True)
    for name, weight in resumed.model.state_dict().items():
        assert torch.equal(weight, straight.model.state_dict()[name]), name

    # The directory is an expert the simulate command can run.
    controller = make_controller(f"expert:{tmp_path / 'straight'}")
    assert isinstance(controller, MpcController)
    expert = json.loads((tmp_path / "straight" / "expert.json").read_text())
    assert expert["training"]["episodes_done"] == 4 and expert["training"]["git_commit"]


def test_resume_refuses_a_mismatched_or_corrupted_checkpoint(tmp_path):
    train(tiny_config(episodes=0), tmp_path / "run", progress=False)
    with pytest.raises(TrainingError, match="another configuration"):
        train(tiny_config(seed=3), tmp_path / "run", resume=True, progress=False)
    with pytest.raises(TrainingError, match="already holds a run"):
        train(tiny_config(), tmp_path / "run", progress=False)
    (tmp_path / "run" / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(TrainingError, match="cannot read checkpoint"):
        train(tiny_config(episodes=0), tmp_path / "run", resume=True, progress=False)


def test_a_checkpoint_from_before_a_new_setting_resumes_with_its_default(tmp_path):
    train(tiny_config(episodes=0), tmp_path / "run", progress=False)
    path = tmp_path / "run" / "checkpoint.pt"
    checkpoint = torch.load(path, weights_only=False)
    del checkpoint["config"]["mpc"]["action_half_range"]  # written before it existed
    torch.save(checkpoint, path)
    resumed = train(tiny_config(episodes=1), tmp_path / "run", resume=True, progress=False)
    assert resumed.next_episode == 3


def test_train_command_reports_bad_input_with_exit_code_2(tmp_path):
    def run(*args):
        return subprocess.run(
            [sys.executable, "-m", "drake_metaloco.programs.train", *args],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )

    result = run("--set", "condition=moon", "--out", "x")
    assert result.returncode == 2 and "valid scenarios" in result.stderr
    result = run("--set", "mpc.action_half_range=[0.1, 0, 0.2]", "--out", "x")
    assert result.returncode == 2 and "3 positive numbers" in result.stderr
    result = run("--set", "epochs=5", "--out", "x")
    assert (
        result.returncode == 2
        and "unknown recipe setting(s) epochs; valid: condition" in result.stderr
    )
    result = run("--set", "three_leg_stance=yes", "--out", "x")
    assert result.returncode == 2 and "none, always, after-loss" in result.stderr
    result = run("--recipe", "missing.yaml", "--out", "x")
    assert result.returncode == 2 and "cannot read recipe missing.yaml" in result.stderr
    assert not (tmp_path / "x").exists()
    assert "Traceback" not in result.stderr


def test_corrupted_expert_gives_a_clear_error(tmp_path):
    (tmp_path / "model.pt").write_bytes(b"garbage")
    with pytest.raises(ControllerError, match="cannot load expert"):
        make_controller(f"expert:{tmp_path}")
    with pytest.raises(ControllerError, match="no expert 'nobody'"):
        make_controller("expert:nobody")


def test_the_same_command_continues_a_run_and_refuses_a_changed_recipe(tmp_path, capsys):
    from drake_metaloco.programs.train import main

    recipe = tiny_recipe(tmp_path, episodes=1, duration_s=0.2)
    out = tmp_path / "run"
    assert main(["--recipe", str(recipe), "--out", str(out)]) == 0
    saved = (out / "recipe.yaml").read_text()
    assert "population: 8" in saved and "height_target: 0.175" in saved  # resolved
    # Again, extended: it continues from the checkpoint.
    assert main(["--recipe", str(recipe), "--set", "episodes=2", "--out", str(out)]) == 0
    assert "3 episodes" in capsys.readouterr().out
    # Another setting: refused, the run left as it was (its recipe too).
    recorded = (out / "recipe.yaml").read_text()
    assert main(["--recipe", str(recipe), "--set", "seed=7", "--out", str(out)]) == 2
    assert "another configuration" in capsys.readouterr().err
    assert (out / "recipe.yaml").read_text() == recorded
    assert len((out / "training_log.csv").read_text().splitlines()) == 1 + 3
    # The recorded recipe remakes the run.
    expert = json.loads((out / "expert.json").read_text())
    assert expert["training"]["command"] == (
        f"python -m drake_metaloco.train --recipe {out / 'recipe.yaml'} --out {out}"
    )


def test_ctrl_c_keeps_the_last_checkpoint_and_the_same_command_continues(tmp_path):
    import signal

    from drake_metaloco.programs.train import main

    recipe = tiny_recipe(tmp_path, episodes=50, duration_s=0.3)
    out = tmp_path / "run"
    command = [sys.executable, "-m", "drake_metaloco.train", "--recipe", str(recipe)]
    process = subprocess.Popen(  # Ctrl-C's default back: see test_simulate.default_ctrl_c
        [*command, "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,  # tqdm's "\r" redraws read as lines
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    # The progress bar counts an episode once its checkpoint is written: Ctrl-C then
    # lands in the second episode.
    said = []
    for line in process.stderr:
        said.append(line)
        if " 1/51 " in line:
            process.send_signal(signal.SIGINT)
            break
    else:
        pytest.fail(f"no episode finished: {''.join(said)[-3000:]}")
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr[-3000:]
    lines = [line for line in stderr.splitlines() if "interrupted" in line or "Trace" in line]
    assert lines == [
        f"interrupted: the run in {out} continues from its last finished episode with the "
        "same command"
    ]
    logged = (out / "training_log.csv").read_text().splitlines()
    done = len(logged) - 1  # episodes finished, 1 random + MPC
    assert done >= 1
    extended = f"episodes={done}"  # one MPC episode more than it has
    assert main(["--recipe", str(recipe), "--set", extended, "--out", str(out)]) == 0
    rows = (out / "training_log.csv").read_text().splitlines()
    assert rows[: len(logged)] == logged and len(rows) == len(logged) + 1


KILL_AT_RENAME = """
import os, signal, sys
from drake_metaloco.programs.train import main
renames, kill_at = [0], int(sys.argv[1])
rename = os.replace
def replace(source, target):
    renames[0] += 1
    if renames[0] == kill_at:  # kill -9 with this file written and not yet renamed
        os.kill(os.getpid(), signal.SIGKILL)
    rename(source, target)
os.replace = replace
sys.exit(main(sys.argv[2:]))
"""


def test_a_kill_at_any_checkpoint_write_resumes_with_the_same_command(tmp_path):
    from drake_metaloco.programs.train import main

    recipe = tiny_recipe(tmp_path, episodes=1, duration_s=0.2)
    reference = tmp_path / "reference"
    assert main(["--recipe", str(recipe), "--out", str(reference)]) == 0
    # Renames: the recipe, then per checkpoint the dataset, the checkpoint (the commit),
    # the log, the model, expert.json. Killed at each of the first checkpoint's and at
    # the commit of the second.
    for kill_at in (2, 3, 4, 5, 6, 8):
        out = tmp_path / f"killed_at_{kill_at}"
        command = ["--recipe", str(recipe), "--out", str(out)]
        killed = subprocess.run(
            [sys.executable, "-c", KILL_AT_RENAME, str(kill_at), *command],
            capture_output=True,
            text=True,
        )
        assert killed.returncode == -9, killed.stderr[-2000:]
        assert main(command) == 0, kill_at
        assert (out / "recipe.yaml").read_text() == (reference / "recipe.yaml").read_text()
        assert _untimed_log(out) == _untimed_log(reference), kill_at
        expert, expected = (
            json.loads((directory / "expert.json").read_text())["training"]
            for directory in (out, reference)
        )
        assert expert["transitions"] == expected["transitions"], kill_at
        for name, weight in torch.load(out / "checkpoint.pt", weights_only=False)["model"].items():
            assert torch.equal(
                weight, torch.load(reference / "checkpoint.pt", weights_only=False)["model"][name]
            ), (kill_at, name)


def _untimed_log(directory) -> list[dict]:
    import csv

    with (directory / "training_log.csv").open() as file:
        return [
            {key: value for key, value in row.items() if "time" not in key and "_ms_" not in key}
            for row in csv.DictReader(file)
        ]
