"""benchmarks/peers.py end to end on a tiny budget: SB3's SAC and PPO on the environment."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3", reason="the [peers] extra is not installed")

PEERS = Path(__file__).resolve().parents[2] / "benchmarks" / "peers.py"
#: Smaller than SB3's defaults, so that each algorithm learns and is evaluated in seconds.
TINY = json.dumps(
    {
        "sac": {"learning_starts": 50, "batch_size": 32},
        "ppo": {"n_steps": 64, "batch_size": 32, "n_epochs": 1},
    }
)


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
    table = (tmp_path / "peers.md").read_text()
    assert "| SAC |" in table and "| PPO |" in table and "our expert" in table.lower()
    assert (tmp_path / "peers.png").stat().st_size > 1000


def test_the_peers_command_refuses_an_unknown_algorithm():
    result = subprocess.run(
        [sys.executable, str(PEERS), "--algorithms", "dqn"], capture_output=True, text=True
    )
    assert result.returncode == 2 and "invalid choice: 'dqn'" in result.stderr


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
