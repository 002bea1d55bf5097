"""The plots studies share: distance bars, grouped bars, condition likelihoods over time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from drake_metaloco.studies.runner import series_of
from drake_metaloco.studies.stats import Rows, mean_of_present


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def smooth(values: np.ndarray, window: int = 10) -> np.ndarray:
    """A moving mean over `window` samples, as long as `values`."""
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="same")


def bar_plot(summary: dict[str, Any], path: Path, title: str, keys=None) -> None:
    """One bar per cell: its mean distance, its standard deviation and its success rate."""
    keys = [k for k in (keys or summary) if k in summary and isinstance(summary[k], dict)]
    if not keys:
        return
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(max(4, 1.2 * len(keys)), 3.5))
    means = [summary[k]["distance_mean_m"] for k in keys]
    stds = [summary[k]["distance_std_m"] for k in keys]
    axis.bar(range(len(keys)), means, yerr=stds, capsize=4, color="tab:blue", alpha=0.8)
    for index, key in enumerate(keys):
        axis.text(
            index,
            0.05,
            f"{summary[key]['success_rate'] * 100:.0f} %",
            ha="center",
            color="white",
            fontsize=8,
        )
    axis.set_xticks(range(len(keys)), keys, rotation=20, ha="right")
    axis.set_ylabel("distance in 10 s (m)")
    axis.set_title(title)
    axis.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def grouped_bar_plot(
    summary,
    labels,
    columns,
    path: Path,
    title: str | None = None,
    figsize=(9, 3.8),
    label_rotation: float = 0.0,
) -> None:
    """Mean distances of `summary[label][column]`: a group of bars per column."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=figsize)
    width = 0.8 / len(labels)
    for index, label in enumerate(labels):
        cells = summary.get(label, {})
        means = [cells.get(c, {}).get("distance_mean_m", np.nan) for c in columns]
        stds = [cells.get(c, {}).get("distance_std_m", np.nan) for c in columns]
        positions = np.arange(len(columns)) + (index - len(labels) / 2 + 0.5) * width
        axis.bar(positions, means, width, yerr=stds, capsize=2, label=label)
    axis.set_xticks(range(len(columns)), columns)
    if label_rotation:
        axis.tick_params(axis="x", labelrotation=label_rotation, labelsize=7)
        for tick in axis.get_xticklabels():
            tick.set_horizontalalignment("right")
    axis.set_ylabel("distance in 10 s (m)")
    if title is not None:
        axis.set_title(title, fontsize=9)
    axis.legend(fontsize=7)
    axis.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def condition_names_of(rows: Rows, label: str) -> list[str]:
    """The condition names of the meta-model of the row `label` ([] if it has none)."""
    from drake_metaloco.blocks.controllers.meta_adapter import (
        META_MODEL_FILE,
        resolve_meta_model,
    )
    from drake_metaloco.learning import MetaModel

    controller = next(row["controller"] for row in rows if row["row"] == label)
    try:
        directory = resolve_meta_model(controller.removeprefix("meta:"))
        return list(MetaModel.load(directory / META_MODEL_FILE).condition_names)
    except (FileNotFoundError, KeyError, ValueError):
        return []


def likelihood_plot(rows: Rows, label: str, path: Path, title: str) -> dict[int, str]:
    """Mean condition likelihoods over episodes against time; returns the majority per second."""
    series = []
    for row in rows:
        if row["row"] != label:
            continue
        data = series_of(row, path.parent)
        if data is not None and "condition_likelihoods" in data:
            series.append((data["condition_times_s"], data["condition_likelihoods"]))
    if not series:
        return {}
    names = condition_names_of(rows, label)
    # Episodes end at a fall: average over the episodes still running at each step.
    longest = max(range(len(series)), key=lambda i: len(series[i][0]))
    times = series[longest][0]
    padded = np.full((len(series), len(times), series[0][1].shape[1]), np.nan)
    for index, (_, values) in enumerate(series):
        padded[index, : len(values)] = values
    likelihoods = mean_of_present(padded)
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(8, 3.5))
    for index in range(likelihoods.shape[1]):
        name = names[index] if index < len(names) else f"condition {index}"
        axis.plot(times, smooth(likelihoods[:, index], 5), label=name)
    axis.set_xlabel("time (s)")
    axis.set_ylabel("condition likelihood")
    axis.set_title(title, fontsize=9)
    axis.legend(fontsize=7)
    axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    majority = {}
    for second in range(int(times[-1]) + 1):
        window = (times >= second) & (times < second + 1)
        if window.any():
            index = int(np.argmax(likelihoods[window].mean(axis=0)))
            majority[second] = names[index] if index < len(names) else str(index)
    return majority
