"""benchmarks/peers.py end to end on tiny budgets: SB3's SAC and PPO and mbrl-lib's PETS on
the environment."""

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

PEERS = Path(__file__).resolve().parents[2] / "benchmarks" / "peers.py"
needs_stable_baselines = pytest.mark.needs_package("stable_baselines3")
needs_mbrl = pytest.mark.needs_package("mbrl")
#: Smaller than SB3's defaults, so that each algorithm learns and is evaluated in seconds.
TINY = json.dumps(
    {
        "sac": {"learning_starts": 50, "batch_size": 32},
        "ppo": {"n_steps": 64, "batch_size": 32, "n_epochs": 1},
    }
)
#: PETS as small as it goes: 20 random transitions, then a 2-member ensemble trained for
#: an epoch every 20 steps and a one-iteration CEM of 10 sequences over 2 steps.
TINY_PETS = json.dumps(
    {
        "pets": {
            "initial_exploration_steps": 20,
            "freq_train_model": 20,
            "num_epochs_train_model": 1,
            "ensemble_size": 2,
            "num_elites": 2,
            "num_layers": 2,
            "hid_size": 32,
            "planning_horizon": 2,
            "cem_population_size": 10,
            "cem_num_iters": 1,
            "num_particles": 1,
        }
    }
)


@needs_stable_baselines
def test_the_peers_command_trains_evaluates_and_writes_the_table_and_plot(tmp_path):
    command = [sys.executable, str(PEERS), "--transitions", "60", "100", "--seeds", "0"]
    command += ["--eval-episodes", "1", "--eval-duration", "0.2", "--hyperparameters", TINY]
    command += ["--out", str(tmp_path), "--work-dir", str(tmp_path / "work")]
    subprocess.run(command, check=True, capture_output=True, text=True, timeout=600)
    with (tmp_path / "peers.csv").open() as file:
        rows = list(csv.DictReader(file))
    # One run per algorithm, evaluated at each budget it passed.
    assert sorted((row["algorithm"], int(row["transitions"])) for row in rows) == [
        ("ppo", 60),
        ("ppo", 100),
        ("sac", 60),
        ("sac", 100),
    ]
    for row in rows:
        assert row["library"].startswith("stable-baselines3 ")
        assert float(row["fall_rate"]) in (0.0, 1.0)  # one evaluation episode
        assert int(row["eval_episodes"]) == 1
    table = (tmp_path / "report.md").read_text()
    assert "| SAC |" in table and "| PPO |" in table and "our expert" in table.lower()
    assert (tmp_path / "peers.png").stat().st_size > 1000
    # The report alone, from the runs in the work folder: the same table, nothing trained.
    again = command + ["--report-only", "--out", str(tmp_path / "again")]
    subprocess.run(again, check=True, capture_output=True, text=True, timeout=120)
    assert (tmp_path / "again" / "report.md").read_text() == table


def test_the_peers_command_refuses_an_unknown_algorithm():
    result = subprocess.run(
        [sys.executable, str(PEERS), "--algorithms", "dqn"], capture_output=True, text=True
    )
    assert result.returncode == 2 and "invalid choice: 'dqn'" in result.stderr


@needs_stable_baselines
def test_the_peers_command_continues_a_run_from_its_checkpoint(tmp_path):
    command = [sys.executable, str(PEERS), "--algorithms", "sac", "--seeds", "0"]
    command += ["--eval-episodes", "1", "--eval-duration", "0.1", "--hyperparameters", TINY]
    command += ["--out", str(tmp_path), "--work-dir", str(tmp_path / "work")]
    subprocess.run(command + ["--transitions", "60"], check=True, capture_output=True, timeout=600)
    state = json.loads((tmp_path / "work" / "sac-seed0" / "state.json").read_text())
    assert state["timesteps"] == 60
    subprocess.run(command + ["--transitions", "60", "90"], check=True, capture_output=True)
    state = json.loads((tmp_path / "work" / "sac-seed0" / "state.json").read_text())
    assert state["timesteps"] == 90  # 30 more, not 90 from scratch
    with (tmp_path / "peers.csv").open() as file:
        assert [int(row["transitions"]) for row in csv.DictReader(file)] == [60, 90]


@needs_mbrl
def test_pets_trains_evaluates_and_continues_from_its_checkpoint(tmp_path):
    command = [sys.executable, str(PEERS), "--algorithms", "pets", "--seeds", "0"]
    command += ["--eval-episodes", "1", "--eval-duration", "0.1", "--hyperparameters", TINY_PETS]
    command += ["--out", str(tmp_path), "--work-dir", str(tmp_path / "work")]
    subprocess.run(command + ["--transitions", "40"], check=True, capture_output=True, timeout=600)
    run = tmp_path / "work" / "pets-seed0"
    assert json.loads((run / "state.json").read_text())["timesteps"] == 40
    assert len(np.load(run / "replay_buffer.npz")["obs"]) == 40  # mbrl's own buffer file
    subprocess.run(command + ["--transitions", "40", "60"], check=True, capture_output=True)
    assert json.loads((run / "state.json").read_text())["timesteps"] == 60  # 20 more
    assert len(np.load(run / "replay_buffer.npz")["obs"]) == 60
    with (tmp_path / "peers.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert [int(row["transitions"]) for row in rows] == [40, 60]
    for row in rows:
        assert row["library"] == "mbrl-lib 0.2.0"
        hyperparameters = json.loads(row["hyperparameters"])  # every setting, stated
        assert hyperparameters["planning_horizon"] == 2 and hyperparameters["model_lr"] == 2.8e-4
        assert float(row["fall_rate"]) in (0.0, 1.0)
    table = (tmp_path / "report.md").read_text()
    assert "| PETS | mbrl-lib 0.2.0 | note 1 |" in table and "Note 1: `{" in table


@needs_mbrl
def test_pets_plans_on_the_environments_reward_and_fall_test(tmp_path):
    """The planner's reward and termination, batched, are the environment's own."""
    import gymnasium
    import torch

    import drake_metaloco.gym
    from drake_metaloco.blocks.observation import PITCH
    from drake_metaloco.episode import has_fallen

    spec = importlib.util.spec_from_file_location("peers", PEERS)
    peers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(peers)
    pets = peers.pets_module()
    env = gymnasium.make(drake_metaloco.gym.ENV_ID, scenario="default")
    learner = pets.Pets(env, seed=0, hyperparameters=pets.settings(None), capacity=10)
    _, info = env.reset(seed=0)
    next_observation, reward, *_ = env.step(np.zeros(12, dtype=np.float32))
    learner.command = info["commanded_forward_velocity"]
    tipped = next_observation.copy()
    tipped[PITCH] = 1.0
    batch = torch.as_tensor(np.stack([next_observation, tipped]), dtype=torch.float32)
    rewards = learner._reward(torch.zeros(2, 12), batch)
    assert rewards.shape == (2, 1) and rewards[0, 0].item() == pytest.approx(reward, rel=1e-5)
    fallen = learner._termination(torch.zeros(2, 12), batch)
    assert fallen[:, 0].tolist() == [has_fallen(next_observation), has_fallen(tipped)]
    assert fallen[:, 0].tolist() == [False, True]
    env.close()


@needs_mbrl
def test_pets_refuses_a_budget_within_its_random_exploration_and_unknown_settings():
    base = [sys.executable, str(PEERS), "--algorithms", "pets", "--seeds", "0"]
    result = subprocess.run(base + ["--transitions", "500"], capture_output=True, text=True)
    assert result.returncode == 2 and "initial_exploration_steps" in result.stderr
    unknown = json.dumps({"pets": {"horizon": 5}})
    result = subprocess.run(base + ["--hyperparameters", unknown], capture_output=True, text=True)
    assert result.returncode == 2 and "no hyperparameters ['horizon']" in result.stderr
