"""What a meta-training run writes beside its model: the log's curve, and the rerun that
completes a folder left with the model but not its curve (a kill during the plot)."""

from __future__ import annotations

import csv
from pathlib import Path

from drake_metaloco.programs.artifacts import atomic_save_figure, output_lock
from drake_metaloco.programs.recipes import RECIPE_FILE

META_LOG_FILE = "meta_training_log.csv"
META_CURVE_FILE = "meta_learning_curve.png"


def plot_meta_learning_curve(log_path: Path, path: Path) -> None:
    """Each condition's mean inner-loop loss over the outer iterations, from the log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with log_path.open() as file:
        rows = list(csv.DictReader(file))
    names = [name for name in rows[0] if name not in ("iteration", "meta_step")]
    figure, axes = plt.subplots(figsize=(7, 4))
    for name in names:
        logged = [row for row in rows if row[name]]  # empty: not drawn since the last row
        iterations = [int(row["iteration"]) for row in logged]
        axes.plot(iterations, [float(row[name]) for row in logged], label=name, linewidth=1)
    axes.set_yscale("log")
    axes.set_xlabel("outer iteration")
    axes.set_ylabel("inner-loop loss (normalised Δs MSE)")
    axes.set_title(f"Reptile: {path.parent.name}")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    atomic_save_figure(figure, path)


def complete_missing_curve(out: Path, recipe: str, finished_file: str) -> str | None:
    """Where `out` holds the finished model (`finished_file`) of this `recipe` (its
    recipe.yaml's text) and its log but not the log's curve, plots the curve and returns
    a line saying so; else None (the folder is the caller's to refuse or to write)."""
    if not all((out / name).is_file() for name in (finished_file, META_LOG_FILE, RECIPE_FILE)):
        return None
    if (out / META_CURVE_FILE).is_file() or (out / RECIPE_FILE).read_text() != recipe:
        return None
    with output_lock(out):
        plot_meta_learning_curve(out / META_LOG_FILE, out / META_CURVE_FILE)
    return f"{out} held this recipe's model but not its curve; wrote {out / META_CURVE_FILE}"
