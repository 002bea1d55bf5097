"""A training run's log, one row per episode, its reward column and its learning curve."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from drake_metaloco.blocks.observation import reward_indices
from drake_metaloco.episode import EpisodeLog
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_reward
from drake_metaloco.programs.artifacts import atomic_save_figure
from drake_metaloco.robots import RobotDescription

LOG_FILE = "training_log.csv"
CURVE_FILE = "learning_curve.png"
LOG_COLUMNS = (
    "episode",
    "controller",
    "seed",
    "duration_s",
    "distance_m",
    "fell",
    "fell_at_s",
    "reward",
    "train_loss",
    "heldout_loss",
    "transitions",
    "mpc_step_ms_median",
    "train_time_s",
    "episode_wall_time_s",
    "total_wall_time_s",
)


def episode_reward(
    log: EpisodeLog, reward_config: MpcConfig, robot: RobotDescription | None = None
) -> float:
    """The MPC's own reward summed over the episode's visited states (of `robot`,
    default SpotMicro)."""
    reward = make_reward(reward_config, reward_indices(robot))
    states = torch.as_tensor(log.observations[1:], dtype=torch.float32)
    commands = torch.as_tensor(log.commands, dtype=torch.float32)
    return float(reward(states, commands).sum()) if len(states) else 0.0


def plot_learning_curve(rows: list[dict[str, Any]], condition: str, path: Path) -> None:
    """The distance of each episode (grey random, blue MPC, red a fall) over the model's
    train and held-out losses, written to `path` whole or not at all."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = [row["episode"] for row in rows]
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    colors = [
        "tab:gray" if row["controller"] == "random" else ("tab:red" if row["fell"] else "tab:blue")
        for row in rows
    ]
    top.scatter(episodes, [row["distance_m"] for row in rows], c=colors, s=12)
    top.set_ylabel("distance in 10 s (m)")
    top.set_title(f"{condition}: grey random, blue MPC, red fell")
    top.grid(alpha=0.3)
    bottom.plot(episodes, [row["train_loss"] for row in rows], label="train")
    bottom.plot(episodes, [row["heldout_loss"] for row in rows], label="held-out")
    bottom.set_yscale("log")
    bottom.set_ylabel("model MSE (normalised Δs)")
    bottom.set_xlabel("episode")
    bottom.legend()
    bottom.grid(alpha=0.3)
    figure.tight_layout()
    atomic_save_figure(figure, path)
