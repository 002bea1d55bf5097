"""The paper's studies as one command: episodes in parallel, a report, plots, statistics.

    python -m drake_metaloco.evaluate --list
    python -m drake_metaloco.evaluate --study expert --out results/expert
    python -m drake_metaloco.evaluate --study velocity_tracking --workers 2

Each study writes `episodes.csv` (one row per episode), `report.md` (our figures beside
the paper's), PNG plots and `summary.json`. Re-running with the same `--out` skips the
episodes already done, so an interrupted study continues where it stopped.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from drake_metaloco.blocks.controllers import ControllerError
from drake_metaloco.scenario import ScenarioError

SERIES_DIR = "series"


@dataclasses.dataclass(frozen=True)
class EpisodeTask:
    """One episode of a study: which controller, in which scenario, with which seed."""

    row: str  # e.g. the controller's label in the report
    column: str  # e.g. the condition
    controller: str
    scenario: str
    seed: int
    scenario_text: str = ""
    duration_s: float | None = None
    keep_series: bool = False

    @property
    def key(self) -> str:
        return f"{self.row}|{self.column}|{self.seed}"

    @property
    def series_name(self) -> str:
        return series_file_name(self.key)


def series_file_name(key: str) -> str:
    """The file of an episode's time series, from its task key."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in key)
    return f"{safe}.npz"


# Episodes ------------------------------------------------------------------------------

_RUNNERS: dict[tuple[str, str, str], Any] = {}  # per worker process: reuse diagrams


def run_task(task: EpisodeTask) -> tuple[dict[str, Any], dict[str, np.ndarray] | None]:
    """Runs one episode (in whichever process or Ray worker) and returns its metrics row
    and, for a task that keeps it, its time series (written by the caller, so a worker on
    another machine needs no access to the output directory)."""
    from drake_metaloco.blocks.controllers import make_controller
    from drake_metaloco.blocks.observation import FORWARD_VELOCITY
    from drake_metaloco.diagram import MakeScenarioDiagram
    from drake_metaloco.episode import EpisodeRunner, episode_metrics
    from drake_metaloco.scenario import load_scenario

    cache_key = (task.controller, task.scenario, task.scenario_text)
    if cache_key not in _RUNNERS:
        scenario = load_scenario(task.scenario, text=task.scenario_text or None)
        systems = MakeScenarioDiagram(scenario, make_controller(task.controller))
        _RUNNERS[cache_key] = (EpisodeRunner(systems), scenario)
    runner, scenario = _RUNNERS[cache_key]
    log = runner.run(duration_s=task.duration_s or scenario.duration_s, seed=task.seed)
    row = dataclasses.asdict(task) | episode_metrics(log)
    row["key"] = task.key
    if not task.keep_series:
        return row, None
    series = {
        "times_s": log.times_s,
        "commanded_velocity": np.append(log.commands, np.nan)[: len(log.times_s)],
        "forward_velocity": log.observations[:, FORWARD_VELOCITY],
        "base_positions": log.base_positions,
    }
    series |= {
        k: np.asarray(v)
        for k, v in log.extras.items()
        if isinstance(v, np.ndarray) and v.dtype.kind in "fiub"
    }
    return row, series


def _init_worker() -> None:
    from drake_metaloco.blocks.controllers import set_torch_threads

    set_torch_threads(1)  # one thread per worker process: the threading rule


def _run_task_in_worker(task: EpisodeTask) -> tuple[dict[str, Any], dict | None]:
    _init_worker()
    return run_task(task)


EXECUTORS = ("local", "ray")


def _check_executor(executor: str) -> None:
    if executor not in EXECUTORS:
        raise EvaluationError(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")


def run_tasks(
    tasks: list[EpisodeTask],
    *,
    workers: int,
    series_dir: Path,
    done: Callable[[dict[str, Any]], None],
    progress: bool = True,
    executor: str = "local",
    ray_address: str | None = None,
) -> None:
    """Runs tasks and calls `done` with each row as it finishes.

    `local`: on `workers` processes of this machine (1: in this process). `ray`: as Ray
    tasks of one CPU each, on the cluster at `ray_address`, or on a local Ray of
    `workers` CPUs when it is None. Every episode is seeded and single-threaded, so the
    rows do not depend on the executor or the number of workers.
    """
    _check_executor(executor)
    if not tasks:
        return
    bar = tqdm(total=len(tasks), disable=not progress, unit="episode", file=sys.stderr)

    def finish(result: tuple[dict[str, Any], dict | None]) -> None:
        row, series = result
        if series is not None:
            _write_series(series_dir / series_file_name(row["key"]), series)
        done(row)
        bar.update(1)

    if executor == "ray":
        for result in _ray_results(tasks, workers=workers, address=ray_address):
            finish(result)
    elif workers <= 1:
        _init_worker()
        for task in tasks:
            finish(run_task(task))
    else:
        import multiprocessing

        context = multiprocessing.get_context("fork")
        with context.Pool(workers, initializer=_init_worker) as pool:
            for result in pool.imap_unordered(run_task, tasks):
                finish(result)
    bar.close()


def _ray_results(
    tasks: list[EpisodeTask], *, workers: int, address: str | None
) -> Iterable[tuple[dict[str, Any], dict | None]]:
    """Yields task results as Ray finishes them; starts (and stops) a local Ray if needed."""
    try:
        import ray
    except ImportError:
        raise EvaluationError(
            "--executor ray needs Ray: pip install 'drake_metaloco[ray]'"
        ) from None
    started_here = not ray.is_initialized()
    if started_here:
        options: dict[str, Any] = {
            "log_to_driver": False,
            "include_dashboard": False,
            "configure_logging": False,
        }
        if address:
            ray.init(address=address, **options)
        else:
            ray.init(num_cpus=workers, **options)
    try:
        remote = ray.remote(num_cpus=1, max_retries=2)(_run_task_in_worker)
        pending = [remote.remote(task) for task in tasks]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started_here:
            ray.shutdown()


def _write_series(path: Path, series: dict[str, np.ndarray]) -> None:
    """Writes a series file atomically: a study interrupted mid-write leaves none."""
    partial = path.with_name(path.name + ".partial")
    with partial.open("wb") as file:
        np.savez_compressed(file, **series)
    partial.replace(path)


# Results on disk -----------------------------------------------------------------------


class EpisodeTable:
    """episodes.csv: appended row by row, so an interrupted study loses nothing."""

    def __init__(self, path: Path) -> None:
        self.path = path
        # As written, so that rewriting the file (for a new column) changes no value's text.
        self._text_rows: list[dict[str, str]] = []
        if path.is_file():
            with path.open(newline="") as file:
                self._text_rows = list(csv.DictReader(file))
        self.rows: list[dict[str, Any]] = [_parse_row(row) for row in self._text_rows]
        self._columns = list(self._text_rows[0]) if self._text_rows else None

    @property
    def done_keys(self) -> set[str]:
        return {row["key"] for row in self.rows}

    def append(self, row: dict[str, Any]) -> None:
        text_row = {k: str(v) if v is not None else "" for k, v in row.items()}
        new_columns = [key for key in row if key not in (self._columns or [])]
        if self._columns is None or new_columns:
            # A column first seen now (e.g. velocity_rmse_mps): rewrite with the union.
            self._columns = [*(self._columns or []), *new_columns]
            temporary = self.path.with_name(self.path.name + ".tmp")
            with temporary.open("w", newline="") as file:
                writer = csv.DictWriter(file, fieldnames=self._columns, restval="")
                writer.writeheader()
                writer.writerows(self._text_rows)
            os.replace(temporary, self.path)
        with self.path.open("a", newline="") as file:
            csv.DictWriter(file, fieldnames=self._columns, restval="").writerow(text_row)
        self._text_rows.append(text_row)
        self.rows.append(_parse_row(text_row))

    def remove(self, keys: set[str]) -> int:
        """Forgets the episodes with these keys (rewritten atomically); returns how many."""
        kept = [row for row in self._text_rows if row["key"] not in keys]
        removed = len(self._text_rows) - len(kept)
        if removed:
            temporary = self.path.with_name(self.path.name + ".tmp")
            with temporary.open("w", newline="") as file:
                writer = csv.DictWriter(file, fieldnames=self._columns, restval="")
                writer.writeheader()
                writer.writerows(kept)
            os.replace(temporary, self.path)
            self._text_rows = kept
            self.rows = [_parse_row(row) for row in kept]
        return removed


_TEXT_COLUMNS = ("row", "column", "controller", "scenario", "scenario_text", "key")


#: Columns that measure this machine's speed, not the episode: they differ run to run.
TIMING_COLUMNS = frozenset(
    {"wall_time_s", "realtime_factor", "mpc_step_ms_median", "adapter_step_ms_median"}
)


def episode_outcomes(path: Path) -> dict[str, dict[str, Any]]:
    """An `episodes.csv`'s rows by key, parsed, without the timing columns: what must not
    depend on where or how the episodes ran (compared exactly: the floats are as written)."""
    with path.open(newline="") as file:
        return {
            row["key"]: {k: v for k, v in _parse_row(row).items() if k not in TIMING_COLUMNS}
            for row in csv.DictReader(file)
        }


def _parse_row(row: dict[str, str]) -> dict[str, Any]:
    parsed: dict[str, Any] = {}
    for key, value in row.items():
        if value in ("True", "False"):
            parsed[key] = value == "True"
        elif value in ("", "None"):
            parsed[key] = None
        elif key in _TEXT_COLUMNS:
            parsed[key] = value
        else:
            try:
                parsed[key] = float(value) if key not in ("seed",) else int(float(value))
            except ValueError:
                parsed[key] = value
    return parsed


# Statistics ----------------------------------------------------------------------------


def mean_std(values: Iterable[float]) -> tuple[float, float]:
    array = np.asarray([v for v in values if v is not None], dtype=float)
    if array.size == 0:
        return math.nan, math.nan
    return float(array.mean()), float(array.std(ddof=1)) if array.size > 1 else 0.0


def welch_p_value(first: Iterable[float], second: Iterable[float]) -> float:
    """Two-sided Welch t-test p-value."""
    from scipy import stats

    a, b = np.asarray(list(first), float), np.asarray(list(second), float)
    if a.size < 2 or b.size < 2:
        return math.nan
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def cell_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    distance = mean_std(row["distance_m"] for row in rows)
    successes = sum(not row["fell"] for row in rows)
    summary = {
        "episodes": len(rows),
        "success_rate": successes / len(rows) if rows else math.nan,
        "distance_mean_m": distance[0],
        "distance_std_m": distance[1],
        "jerk_rms_mean": mean_std(row["desired_joint_jerk_rms"] for row in rows)[0],
    }
    if any(row.get("velocity_rmse_mps") is not None for row in rows):
        summary["velocity_rmse_mean_mps"] = mean_std(r.get("velocity_rmse_mps") for r in rows)[0]
    step_times = [r["mpc_step_ms_median"] for r in rows if r.get("mpc_step_ms_median") is not None]
    if step_times:
        summary["mpc_step_ms_median"] = float(np.median(step_times))
    return summary


def format_cell(summary: dict[str, Any]) -> str:
    return (
        f"{summary['success_rate'] * 100:.0f} %, {summary['distance_mean_m']:.2f} ± "
        f"{summary['distance_std_m']:.2f} m"
    )


def group_rows(rows: list[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["row"], row["column"]), []).append(row)
    return groups


# Studies -------------------------------------------------------------------------------


@dataclasses.dataclass
class Study:
    name: str
    description: str
    default_episodes: int
    tasks: Callable[[int, int], list[EpisodeTask]]
    report: Callable[[list[dict[str, Any]], Path], tuple[str, dict[str, Any]]]
    #: Shipped models whose `evaluation` entry this study's summary becomes.
    records_evaluation_of: tuple[str, ...] = ()


def _seeds(seed: int, episodes: int) -> list[int]:
    return [seed * 1000 + 10_000 + episode for episode in range(episodes)]


DEFAULT_EXPERT = "expert:default"
EXPERT_CONDITIONS = ("default", "amputation", "damaged_motor", "push", "slippery", "lateral_force")
PAPER_EXPERT = {
    "default": "100 %, 3.2 ± 0.2 m (Table I)",
    "slippery": "20 %, 0.7 ± 0.7 m (Table I)",
    "lateral_force": "40 %, 2.0 ± 1.0 m (Table I)",
    "damaged_motor": "100 %, 0.7 ± 0.2 m (Table I)",
    "amputation": "keeps walking on three legs (Fig. 5d)",
    "push": "withstands several 10 N pushes of 0.2 s",
}


def _expert_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask("default expert", condition, DEFAULT_EXPERT, condition, s)
        for condition in EXPERT_CONDITIONS
        for s in _seeds(seed, episodes)
    ]


def _expert_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    lines = [
        "| condition | ours: success, distance | paper |",
        "|---|---|---|",
    ]
    summary = {}
    for condition in EXPERT_CONDITIONS:
        cell = groups.get(("default expert", condition))
        if not cell:
            continue
        summary[condition] = cell_summary(cell)
        lines.append(
            f"| {condition} | {format_cell(summary[condition])} | {PAPER_EXPERT[condition]} |"
        )
    _bar_plot(summary, out / "distance_per_condition.png", "default expert, 10 s episodes")
    return "\n".join(lines), summary


AMPUTATION_EXPERT = "expert:amputation"
META_THREE_LEGS = "meta:three_legs"
AMPUTATION_ROWS = (
    ("default expert", DEFAULT_EXPERT),
    ("from scratch, four-legged box", "expert:amputation_from_scratch"),
    ("default model in the stance box, untrained", "expert:amputation_stance_untrained"),
    ("fine-tuned from default, four-legged box", "expert:amputation_finetuned_no_stance"),
    ("stance, from scratch", "expert:amputation_stance_scratch"),
    ("stance + fine-tuned from default (amputation expert)", AMPUTATION_EXPERT),
    ("meta-trained, three legs", META_THREE_LEGS),
)
LEGS = ("front_right", "front_left", "rear_left", "rear_right")
ANY_LEG_ROWS = (
    ("stand", "stand"),
    ("default expert", DEFAULT_EXPERT),
    ("meta-trained, three legs", META_THREE_LEGS),
)
PAPER_THREE_LEGS = "walks with a missing leg after 300 episodes in that condition (Fig. 5d)"


def _one_scenario_tasks(
    rows: Iterable[tuple[str, str]], scenario: str, episodes: int, seed: int
) -> list[EpisodeTask]:
    """Each (label, controller) row in one scenario, its column, over the study's seeds."""
    return [
        EpisodeTask(label, scenario, controller, scenario, s)
        for label, controller in rows
        for s in _seeds(seed, episodes)
    ]


def _one_scenario_cells(
    episodes: list[dict[str, Any]], rows: Iterable[tuple[str, str]], scenario: str
) -> list[tuple[str, list[dict[str, Any]]]]:
    """(label, its episodes) of each (label, controller) row with episodes in the scenario."""
    groups = group_rows(episodes)
    return [(label, groups[(label, scenario)]) for label, _ in rows if (label, scenario) in groups]


def _amputation_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return _one_scenario_tasks(AMPUTATION_ROWS, "amputation", episodes, seed)


def _amputation_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    lines = [
        "| controller | success, distance | time before the fall (s) | paper |",
        "|---|---|---|---|",
    ]
    summary = {}
    for label, cell in _one_scenario_cells(rows, AMPUTATION_ROWS, "amputation"):
        up = mean_std(row["duration_s"] for row in cell)  # an episode ends at its fall
        summary[label] = cell_summary(cell) | {"time_up_mean_s": up[0], "time_up_std_s": up[1]}
        paper = PAPER_THREE_LEGS if label.endswith("(amputation expert)") else "—"
        lines.append(
            f"| {label} | {format_cell(summary[label])} | {up[0]:.1f} ± {up[1]:.1f} | {paper} |"
        )
    _bar_plot(summary, out / "distance_on_three_legs.png", "front-right lower leg missing, 10 s")
    return "\n".join(lines), summary


def _leg_text(leg: str, start_s: float = 0.0) -> str:
    return f"{{amputations: [{{leg: {leg}, start_s: {start_s}}}]}}"


def _any_leg_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(label, leg, controller, "amputation", s, scenario_text=_leg_text(leg))
        for label, controller in ANY_LEG_ROWS
        for leg in LEGS
        for s in _seeds(seed, episodes)
    ]


def _any_leg_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    lines = [
        "| controller \\ lower leg missing | " + " | ".join(LEGS) + " |",
        "|---|" + "---|" * len(LEGS),
    ]
    summary: dict[str, Any] = {}
    for label, _ in ANY_LEG_ROWS:
        cells = []
        for leg in LEGS:
            cell = groups.get((label, leg))
            if cell:
                up = mean_std(row["duration_s"] for row in cell)
                summary.setdefault(label, {})[leg] = cell_summary(cell) | {"time_up_mean_s": up[0]}
                cells.append(f"{format_cell(summary[label][leg])} (up {up[0]:.1f} s)")
            else:
                cells.append("–")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append(f"\nPaper: {PAPER_THREE_LEGS}; one leg only, no figure per leg.")
    _grouped_bar_plot(
        summary,
        [label for label, _ in ANY_LEG_ROWS],
        LEGS,
        out / "distance_per_missing_leg.png",
        "one lower leg missing from the start",
    )
    return "\n".join(lines), summary


def leg_loss_time_s(seed: int) -> float:
    """When the leg is lost in a `leg_loss` episode: 2.0 to 6.0 s in 0.1 s steps, by seed."""
    return 2.0 + (seed * 37 % 41) / 10.0


def _leg_loss_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    label = "meta-trained, three legs"
    tasks = [
        EpisodeTask(label, "no damage", META_THREE_LEGS, "default", s, keep_series=True)
        for s in _seeds(seed, episodes)
    ]
    for leg in LEGS:
        for s in _seeds(seed, episodes):
            text = _leg_text(leg, leg_loss_time_s(s))
            tasks.append(
                EpisodeTask(label, leg, META_THREE_LEGS, "default", s, text, keep_series=True)
            )
    return tasks


def _leg_loss_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    label = "meta-trained, three legs"
    names = _condition_names_of(rows, label)
    lines = [
        "| lower leg lost | success | distance in 10 s | before the loss | after the loss "
        "| most likely condition 0.5–1.5 s after the loss |",
        "|---|---|---|---|---|---|",
    ]
    summary: dict[str, Any] = {}
    for column in ("no damage", *LEGS):
        cell = groups.get((label, column))
        if not cell:
            continue
        before, after, chosen = [], [], []
        for row in cell:
            data = _series_of(row, out)
            if data is None or column == "no damage":
                continue
            loss = leg_loss_time_s(int(row["seed"]))
            times, x = data["times_s"], data["base_positions"][:, 0]
            at_loss = int(np.searchsorted(times, loss))
            if at_loss < len(times):
                before.append(float(x[at_loss] - x[0]))
                after.append(float(x[-1] - x[at_loss]))
            if "condition_likelihoods" in data and names:
                window = (data["condition_times_s"] >= loss + 0.5) & (
                    data["condition_times_s"] < loss + 1.5
                )
                if window.any():
                    mean = data["condition_likelihoods"][window].mean(axis=0)
                    chosen.append(names[int(np.argmax(mean))])
        summary[column] = cell_summary(cell)
        if column == "no damage":
            lines.append(f"| none (four legs) | {format_cell(summary[column])} | | | | |")
            continue
        summary[column] |= {
            "distance_before_loss_mean_m": mean_std(before)[0],
            "distance_after_loss_mean_m": mean_std(after)[0],
            "detected_as": {name: chosen.count(name) for name in sorted(set(chosen))},
        }
        detected = ", ".join(
            f"{name} ×{count}" for name, count in summary[column]["detected_as"].items()
        )
        lines.append(
            f"| {column} | {summary[column]['success_rate'] * 100:.0f} % | "
            f"{summary[column]['distance_mean_m']:.2f} ± {summary[column]['distance_std_m']:.2f} m"
            f" | {mean_std(before)[0]:.2f} m | {mean_std(after)[0]:.2f} m | {detected} |"
        )
    lines.append(
        "\nThe leg is lost at 2.0–6.0 s (by seed, `leg_loss_time_s`); an episode that falls "
        "counts its distance up to the fall. Paper: adapts online to the damage it was "
        "meta-trained on (Sec. V-C); no three-legged figure."
    )
    _leg_loss_plot(rows, out, names)
    return "\n".join(lines), summary


def _series_of(row: dict[str, Any], out: Path) -> dict[str, np.ndarray] | None:
    file = out / SERIES_DIR / EpisodeTask(**_task_fields(row)).series_name
    if not file.is_file():
        return None
    with np.load(file, allow_pickle=False) as data:
        return {key: data[key] for key in data.files}


def _leg_loss_plot(rows: list[dict[str, Any]], out: Path, names: list[str]) -> None:
    """Mean condition likelihoods against the time since the loss, one panel per leg."""
    from drake_metaloco.blocks.controllers.base import CONTROL_PERIOD_S

    plt = _pyplot()
    figure, axes = plt.subplots(1, len(LEGS), figsize=(14, 3.2), sharey=True)
    for axis, leg in zip(axes, LEGS, strict=True):
        curves = []
        for row in rows:
            if row["column"] != leg:
                continue
            data = _series_of(row, out)
            if data is None or "condition_likelihoods" not in data:
                continue
            relative = data["condition_times_s"] - leg_loss_time_s(int(row["seed"]))
            grid = np.arange(-1.0, 3.0, CONTROL_PERIOD_S)
            likelihoods = data["condition_likelihoods"]
            curve = np.full((len(grid), likelihoods.shape[1]), np.nan)
            inside = (grid >= relative[0]) & (grid <= relative[-1])
            for index in range(likelihoods.shape[1]):
                curve[inside, index] = np.interp(grid[inside], relative, likelihoods[:, index])
            curves.append(curve)
        if not curves:
            continue
        mean = np.nanmean(np.array(curves), axis=0)
        for index in range(mean.shape[1]):
            name = names[index] if index < len(names) else f"condition {index}"
            axis.plot(grid, _smooth(mean[:, index], 5), label=name)
        axis.axvline(0.0, color="k", lw=0.8, ls="--")
        axis.set_title(f"{leg} lower leg lost ({len(curves)} episodes)", fontsize=9)
        axis.set_xlabel("time since the loss (s)")
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("condition likelihood")
    axes[-1].legend(fontsize=6)
    figure.tight_layout()
    figure.savefig(out / "leg_loss_likelihoods.png", dpi=110)
    plt.close(figure)


def _grouped_bar_plot(summary, labels, columns, path: Path, title: str) -> None:
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(9, 3.8))
    width = 0.8 / len(labels)
    for index, label in enumerate(labels):
        cells = summary.get(label, {})
        means = [cells.get(c, {}).get("distance_mean_m", np.nan) for c in columns]
        stds = [cells.get(c, {}).get("distance_std_m", np.nan) for c in columns]
        positions = np.arange(len(columns)) + (index - len(labels) / 2 + 0.5) * width
        axis.bar(positions, means, width, yerr=stds, capsize=2, label=label)
    axis.set_xticks(range(len(columns)), columns)
    axis.set_ylabel("distance in 10 s (m)")
    axis.set_title(title, fontsize=9)
    axis.legend(fontsize=7)
    axis.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


MIRROR_ROWS = (
    ("default expert", DEFAULT_EXPERT),
    ("meta-trained", "meta:four_conditions"),
    ("meta-trained with mirrored data", "meta:four_conditions_mirrored"),
)
MIRROR_COLUMNS = (
    ("+3.5 N (to the left, as trained)", ""),
    (
        "−3.5 N (mirror image)",
        "{pushes: [{start_s: 0.0, duration_s: .inf, force_N: [0.0, -3.5, 0.0]}]}",
    ),
)


def _mirror_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(label, column, controller, "lateral_force", s, scenario_text=text)
        for label, controller in MIRROR_ROWS
        for column, text in MIRROR_COLUMNS
        for s in _seeds(seed, episodes)
    ]


def _mirror_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    columns = [column for column, _ in MIRROR_COLUMNS]
    lines = ["| controller | " + " | ".join(columns) + " |", "|---|---|---|"]
    summary: dict[str, Any] = {}
    for label, _ in MIRROR_ROWS:
        cells = []
        for column in columns:
            cell = groups.get((label, column))
            if cell:
                summary.setdefault(label, {})[column] = cell_summary(cell)
                cells.append(format_cell(summary[label][column]))
            else:
                cells.append("–")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append(
        "\nThe mirrored meta-model is meta-trained on the same experts' data and its mirror "
        "image (`meta_train --mirror`): the lateral force to the right and the blocked "
        "front-left hip become conditions of their own."
    )
    _grouped_bar_plot(
        summary,
        [label for label, _ in MIRROR_ROWS],
        columns,
        out / "lateral_force_both_sides.png",
        "constant 3.5 N lateral force",
    )
    return "\n".join(lines), summary


def _ablation_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    rows = (("constrained", DEFAULT_EXPERT), ("unconstrained", "expert:default_unconstrained"))
    return _one_scenario_tasks(rows, "default", episodes, seed)


def _ablation_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    paper = {
        "constrained": ("3.16 ± 0.12 m", "2.4e3 ± 60"),
        "unconstrained": ("1.64 ± 0.12 m", "1.3e4 ± 260"),
    }
    lines = [
        "| sampling | success | distance | paper distance | desired-joint jerk RMS (rad/s³) "
        "| paper jerk |",
        "|---|---|---|---|---|---|",
    ]
    summary = {}
    for label in ("constrained", "unconstrained"):
        cell = groups.get((label, "default"))
        if not cell:
            continue
        jerk = mean_std(r["desired_joint_jerk_rms"] for r in cell)
        summary[label] = cell_summary(cell) | {"jerk_rms_std": jerk[1]}
        s = summary[label]
        lines.append(
            f"| {label} | {s['success_rate'] * 100:.0f} % | {s['distance_mean_m']:.2f} ± "
            f"{s['distance_std_m']:.2f} m | {paper[label][0]} | {jerk[0]:.3g} ± {jerk[1]:.2g} | "
            f"{paper[label][1]} |"
        )
    if len(summary) == 2:
        a, b = (groups[(label, "default")] for label in ("constrained", "unconstrained"))
        p_distance = welch_p_value([r["distance_m"] for r in a], [r["distance_m"] for r in b])
        p_jerk = welch_p_value(
            [r["desired_joint_jerk_rms"] for r in a], [r["desired_joint_jerk_rms"] for r in b]
        )
        summary["p_value_distance"], summary["p_value_jerk"] = p_distance, p_jerk
        lines.append(
            f"\nWelch t-test: distance p = {p_distance:.2g}, jerk p = {p_jerk:.2g} "
            "(paper: p ≤ 0.001 for both, 20 episodes)."
        )
    _bar_plot(
        summary,
        out / "distance_constrained_vs_unconstrained.png",
        "sampling ablation",
        keys=("constrained", "unconstrained"),
    )
    return "\n".join(lines), summary


VELOCITY_SCENARIOS = ("varying_velocity", "random_velocity")


def _velocity_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask("default expert", scenario, DEFAULT_EXPERT, scenario, s, keep_series=True)
        for scenario in VELOCITY_SCENARIOS
        for s in _seeds(seed, episodes)
    ]


def _velocity_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    lines = [
        "| command | success | forward-velocity RMSE to the command (m/s) | distance |",
        "|---|---|---|---|",
    ]
    summary = {}
    for scenario in VELOCITY_SCENARIOS:
        cell = groups.get(("default expert", scenario))
        if not cell:
            continue
        rmse = mean_std(r.get("velocity_rmse_mps") for r in cell)
        summary[scenario] = cell_summary(cell) | {"velocity_rmse_std_mps": rmse[1]}
        s = summary[scenario]
        lines.append(
            f"| {scenario} | {s['success_rate'] * 100:.0f} % | {rmse[0]:.3f} ± "
            f"{rmse[1]:.3f} | {s['distance_mean_m']:.2f} ± {s['distance_std_m']:.2f} m |"
        )
    lines.append(
        "\nThe paper shows the tracking as a plot (its Fig. 4), with no RMSE; the model "
        "was trained at 0.5 m/s only, as the paper's."
    )
    _velocity_plot(rows, out)
    return "\n".join(lines), summary


def _velocity_plot(rows: list[dict[str, Any]], out: Path) -> None:
    plt = _pyplot()
    figure, axes = plt.subplots(len(VELOCITY_SCENARIOS), 1, figsize=(8, 6), sharex=True)
    for axis, scenario in zip(np.atleast_1d(axes), VELOCITY_SCENARIOS, strict=True):
        cell = sorted((r for r in rows if r["column"] == scenario), key=lambda r: r["seed"])
        for index, row in enumerate(cell[:3]):
            path = out / SERIES_DIR / EpisodeTask(**_task_fields(row)).series_name
            if not path.is_file():
                continue
            series = np.load(path)
            color = f"C{index}"
            axis.plot(
                series["times_s"],
                series["commanded_velocity"],
                "--",
                color=color,
                linewidth=1,
                label=f"command (seed {row['seed']})",
            )
            axis.plot(
                series["times_s"],
                _smooth(series["forward_velocity"]),
                color=color,
                alpha=0.8,
                label=f"measured (seed {row['seed']}, 0.2 s mean)",
            )
        axis.set_title(scenario)
        axis.set_ylabel("forward velocity (m/s)")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    figure.tight_layout()
    figure.savefig(out / "velocity_tracking.png", dpi=110)
    plt.close(figure)


def _smooth(values: np.ndarray, window: int = 10) -> np.ndarray:
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="same")


def _task_fields(row: dict[str, Any]) -> dict[str, Any]:
    names = {field.name for field in dataclasses.fields(EpisodeTask)}
    fields = {k: row[k] for k in names if k in row}
    fields["seed"] = int(fields["seed"])
    fields["scenario_text"] = fields.get("scenario_text") or ""
    return fields


PLANNER_EXPERTS = (
    ("CEM (shipped)", DEFAULT_EXPERT),
    ("random shooting", "expert:default_random_shooting"),
)


def _planner_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return _one_scenario_tasks(PLANNER_EXPERTS, "default", episodes, seed)


def _planner_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    lines = [
        "| planner (10 000 model rows per step) | success, distance | MPC step median |",
        "|---|---|---|",
    ]
    summary = {}
    for label, cell in _one_scenario_cells(rows, PLANNER_EXPERTS, "default"):
        summary[label] = cell_summary(cell)
        step = summary[label].get("mpc_step_ms_median", math.nan)
        lines.append(f"| {label} | {format_cell(summary[label])} | {step:.1f} ms |")
    _bar_plot(
        summary,
        out / "distance_per_planner.png",
        "planners at equal model budget",
        keys=[label for label, _ in PLANNER_EXPERTS],
    )
    return "\n".join(lines), summary


TABLE1_CONDITIONS = ("default", "slippery", "lateral_force", "damaged_motor")
META_FOUR = "meta:four_conditions"
META_FRICTION = "meta:frictions"
TABLE1_ROWS = (
    ("default expert", "expert:default"),
    ("slippery expert", "expert:slippery"),
    ("lateral_force expert", "expert:lateral_force"),
    ("damaged_motor expert", "expert:damaged_motor"),
    ("meta-trained", META_FOUR),
)
# Attribution the paper lacks: how much of the meta row is online adaptation, how much data.
META_FOUR_NO_ADAPTATION = f"{META_FOUR}?inner_steps=0&choose_condition=false"
POOLED_FOUR = "expert:pooled_four"
ATTRIBUTION_ROWS = (
    ("meta-trained, adaptation off", META_FOUR_NO_ADAPTATION),
    ("pooled expert (all four conditions' data, no latents)", POOLED_FOUR),
)
MIRRORED_ROWS = (("meta-trained with mirrored data", "meta:four_conditions_mirrored"),)
TABLE1_ROWS = TABLE1_ROWS + MIRRORED_ROWS + ATTRIBUTION_ROWS
PAPER_TABLE1 = {
    "default expert": (
        "100 %, 3.2 ± 0.2",
        "20 %, 0.7 ± 0.7",
        "40 %, 2.0 ± 1.0",
        "100 %, 0.7 ± 0.2",
    ),
    "slippery expert": (
        "30 %, 1.3 ± 0.5",
        "90 %, 2.4 ± 0.4",
        "10 %, 0.7 ± 0.4",
        "100 %, 0.4 ± 0.1",
    ),
    "lateral_force expert": ("0 %", "0 %", "70 %, 2.3 ± 0.7", "90 %, 0.4 ± 0.1"),
    "damaged_motor expert": (
        "90 %, 0.5 ± 0.2",
        "70 %, 0.3 ± 0.2",
        "30 %, 0.6 ± 0.3",
        "100 %, 2.5 ± 0.1",
    ),
    "meta-trained": ("70 %, 3.0 ± 0.6", "80 %, 2.4 ± 0.7", "40 %, 2.0 ± 1.3", "100 %, 2.7 ± 0.1"),
} | {label: ("—",) * 4 for label, _ in (*MIRRORED_ROWS, *ATTRIBUTION_ROWS)}


def _table1_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(
            label, condition, controller, condition, s, keep_series=controller.startswith("meta:")
        )
        for label, controller in TABLE1_ROWS
        for condition in TABLE1_CONDITIONS
        for s in _seeds(seed, episodes)
    ]


def _table1_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    header = " | ".join(TABLE1_CONDITIONS)
    lines = [
        f"| model \\ condition | {header} | mean distance |",
        "|---|" + "---|" * (len(TABLE1_CONDITIONS) + 1),
    ]
    summary: dict[str, Any] = {}
    for label, _ in TABLE1_ROWS:
        cells = []
        for condition in TABLE1_CONDITIONS:
            cell = groups.get((label, condition))
            if cell:
                summary.setdefault(label, {})[condition] = cell_summary(cell)
                cells.append(format_cell(summary[label][condition]))
            else:
                cells.append("–")
        distances = [c["distance_mean_m"] for c in summary.get(label, {}).values()]
        mean = float(np.mean(distances)) if len(distances) == len(TABLE1_CONDITIONS) else math.nan
        summary.setdefault(label, {})["mean_distance_m"] = mean
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {mean:.2f} m |")
        lines.append("| *paper* | " + " | ".join(f"*{v}*" for v in PAPER_TABLE1[label]) + " | |")
    _table1_plot(summary, out / "table1_distance.png")
    return "\n".join(lines), summary


def _table1_plot(summary: dict[str, Any], path: Path) -> None:
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(9, 4))
    width = 0.8 / len(TABLE1_ROWS)
    for index, (label, _) in enumerate(TABLE1_ROWS):
        cells = summary.get(label, {})
        means = [cells.get(c, {}).get("distance_mean_m", np.nan) for c in TABLE1_CONDITIONS]
        stds = [cells.get(c, {}).get("distance_std_m", np.nan) for c in TABLE1_CONDITIONS]
        positions = np.arange(len(TABLE1_CONDITIONS)) + (index - len(TABLE1_ROWS) / 2 + 0.5) * width
        axis.bar(positions, means, width, yerr=stds, capsize=2, label=label)
    axis.set_xticks(range(len(TABLE1_CONDITIONS)), TABLE1_CONDITIONS)
    axis.set_ylabel("distance in 10 s (m)")
    axis.legend(fontsize=7)
    axis.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


SEQUENCE_ROWS = (("meta-trained", META_FOUR), ("default expert", DEFAULT_EXPERT), *ATTRIBUTION_ROWS)


def _sequence_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(label, "sequence", controller, "sequence", s, keep_series=True)
        for label, controller in SEQUENCE_ROWS
        for s in _seeds(seed, episodes)
    ]


def _sequence_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    paper = {"meta-trained": "5.1 ± 1.5 m", "default expert": "2.6 ± 0.8 m"}
    paper |= {label: "—" for label, _ in ATTRIBUTION_ROWS}
    lines = ["| model | success | distance in 20 s | paper |", "|---|---|---|---|"]
    summary: dict[str, Any] = {}
    for label in paper:
        cell = groups.get((label, "sequence"))
        if not cell:
            continue
        summary[label] = cell_summary(cell)
        s = summary[label]
        lines.append(
            f"| {label} | {s['success_rate'] * 100:.0f} % | {s['distance_mean_m']:.2f} ± "
            f"{s['distance_std_m']:.2f} m | {paper[label]} |"
        )
    if "meta-trained" in summary and "default expert" in summary:
        p = welch_p_value(
            *(
                [r["distance_m"] for r in groups[(label, "sequence")]]
                for label in ("meta-trained", "default expert")
            )
        )
        summary["p_value_distance"] = p
        lines.append(f"\nWelch t-test on distance, meta-trained vs default expert: p = {p:.2g}.")
    _likelihood_plot(
        rows,
        "meta-trained",
        out / "sequence_condition_likelihoods.png",
        "sequence: default → blocked hip (5 s) → slippery (10 s) → lateral force (15 s)",
    )
    return "\n".join(lines), summary


FRICTION_ROWS = (
    ("meta-trained (0.2, 0.4, 0.6)", META_FRICTION),
    ("expert μ 0.2", "expert:slippery"),
    ("expert μ 0.4", "expert:friction_0.4"),
    ("expert μ 0.6", "expert:friction_0.6"),
)


def _decreasing_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(
            label, "decreasing_friction", controller, "decreasing_friction", s, keep_series=True
        )
        for label, controller in FRICTION_ROWS
        for s in _seeds(seed, episodes)
    ]


def _decreasing_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    meta_label = FRICTION_ROWS[0][0]
    lines = ["| model | success | distance | Welch p vs meta |", "|---|---|---|---|"]
    summary: dict[str, Any] = {}
    meta_rows = groups.get((meta_label, "decreasing_friction"), [])
    for label, _ in FRICTION_ROWS:
        cell = groups.get((label, "decreasing_friction"))
        if not cell:
            continue
        summary[label] = cell_summary(cell)
        p = (
            welch_p_value([r["distance_m"] for r in meta_rows], [r["distance_m"] for r in cell])
            if label != meta_label
            else math.nan
        )
        summary[label]["p_value_vs_meta"] = p
        s = summary[label]
        lines.append(
            f"| {label} | {s['success_rate'] * 100:.0f} % | {s['distance_mean_m']:.2f} ± "
            f"{s['distance_std_m']:.2f} m | {'' if label == meta_label else f'{p:.2g}'} |"
        )
    lines.append(
        "\nPaper: meta 3.38 m vs experts 3.07 m (p < 0.05); condition estimate 0.6 "
        "until ~4.5 s, 0.4 until ~7 s, then 0.2."
    )
    shares = _likelihood_plot(
        rows,
        meta_label,
        out / "decreasing_friction_likelihoods.png",
        "decreasing friction 0.8 → 0.1 over 10 s",
    )
    if shares:
        summary["most_likely_condition_by_second"] = shares
        lines.append(
            "\nMost likely condition (meta-trained, majority over episodes) per second: "
            + ", ".join(f"{t}–{t + 1} s: {name}" for t, name in shares.items())
        )
    return "\n".join(lines), summary


SWEEP_FRICTIONS = tuple(round(0.1 + 0.05 * i, 2) for i in range(15))


def _sweep_tasks(episodes: int, seed: int) -> list[EpisodeTask]:
    return [
        EpisodeTask(
            label,
            f"{mu:.2f}",
            controller,
            "default",
            s,
            scenario_text=f"friction: {{times_s: [0.0], values: [{mu}]}}",
        )
        for label, controller in FRICTION_ROWS
        for mu in SWEEP_FRICTIONS
        for s in _seeds(seed, episodes)
    ]


def _sweep_report(rows: list[dict[str, Any]], out: Path) -> tuple[str, dict[str, Any]]:
    groups = group_rows(rows)
    labels = [label for label, _ in FRICTION_ROWS]
    lines = ["| μ | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    summary: dict[str, Any] = {}
    for mu in SWEEP_FRICTIONS:
        cells = []
        for label in labels:
            cell = groups.get((label, f"{mu:.2f}"))
            if cell:
                summary.setdefault(label, {})[f"{mu:.2f}"] = cell_summary(cell)
                cells.append(format_cell(summary[label][f"{mu:.2f}"]))
            else:
                cells.append("–")
        lines.append(f"| {mu:.2f} | " + " | ".join(cells) + " |")
    for label in labels:
        distances = [c["distance_mean_m"] for c in summary.get(label, {}).values()]
        if distances:
            summary[label]["mean_over_sweep_m"] = float(np.mean(distances))
    lines.append(
        "\nMean distance over the sweep: "
        + ", ".join(
            f"{label} {summary[label]['mean_over_sweep_m']:.2f} m"
            for label in labels
            if label in summary
        )
        + ". Paper: the meta-trained model beats each expert over the range."
    )
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(7, 4))
    for label in labels:
        cells = summary.get(label, {})
        mus = [mu for mu in SWEEP_FRICTIONS if f"{mu:.2f}" in cells]
        means = np.array([cells[f"{mu:.2f}"]["distance_mean_m"] for mu in mus])
        stds = np.array([cells[f"{mu:.2f}"]["distance_std_m"] for mu in mus])
        axis.plot(mus, means, marker="o", label=label)
        axis.fill_between(mus, means - stds, means + stds, alpha=0.15)
    axis.set_xlabel("ground friction μ")
    axis.set_ylabel("distance in 10 s (m)")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(out / "friction_sweep.png", dpi=110)
    plt.close(figure)
    return "\n".join(lines), summary


def _likelihood_plot(rows, label: str, path: Path, title: str) -> dict[int, str]:
    """Mean condition likelihoods over episodes against time; returns the majority per second."""
    series = []
    for row in rows:
        if row["row"] != label:
            continue
        file = path.parent / SERIES_DIR / EpisodeTask(**_task_fields(row)).series_name
        if file.is_file():
            data = np.load(file, allow_pickle=False)
            if "condition_likelihoods" in data:
                series.append((data["condition_times_s"], data["condition_likelihoods"]))
    if not series:
        return {}
    names = _condition_names_of(rows, label)
    # Episodes end at a fall: average over the episodes still running at each step.
    longest = max(range(len(series)), key=lambda i: len(series[i][0]))
    times = series[longest][0]
    padded = np.full((len(series), len(times), series[0][1].shape[1]), np.nan)
    for index, (_, values) in enumerate(series):
        padded[index, : len(values)] = values
    likelihoods = np.nanmean(padded, axis=0)
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(8, 3.5))
    for index in range(likelihoods.shape[1]):
        name = names[index] if index < len(names) else f"condition {index}"
        axis.plot(times, _smooth(likelihoods[:, index], 5), label=name)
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


def _condition_names_of(rows, label: str) -> list[str]:
    from drake_metaloco.blocks.controllers.meta_adapter import resolve_meta_model

    controller = next(row["controller"] for row in rows if row["row"] == label)
    from drake_metaloco.blocks.controllers.meta_adapter import META_MODEL_FILE
    from drake_metaloco.learning.meta.reptile import MetaModel

    try:
        directory = resolve_meta_model(controller.removeprefix("meta:"))
        return list(MetaModel.load(directory / META_MODEL_FILE).condition_names)
    except (FileNotFoundError, KeyError, ValueError):
        return []


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _bar_plot(summary: dict[str, Any], path: Path, title: str, keys=None) -> None:
    keys = [k for k in (keys or summary) if k in summary and isinstance(summary[k], dict)]
    if not keys:
        return
    plt = _pyplot()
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


STUDIES: dict[str, Study] = {
    study.name: study
    for study in [
        Study(
            "expert",
            "the default expert in default, amputation, damaged_motor, push, "
            "slippery and lateral_force",
            10,
            _expert_tasks,
            _expert_report,
            records_evaluation_of=(DEFAULT_EXPERT,),
        ),
        Study(
            "amputation",
            "three legs (front-right lower leg missing): the default expert, the expert "
            "trained from scratch, and the stance and fine-tuning that make it walk",
            10,
            _amputation_tasks,
            _amputation_report,
            records_evaluation_of=(AMPUTATION_EXPERT,),
        ),
        Study(
            "amputation_any_leg",
            "each of the four lower legs missing from the start: one controller for all, "
            "against stand and the default expert",
            10,
            _any_leg_tasks,
            _any_leg_report,
        ),
        Study(
            "leg_loss",
            "a lower leg lost at 2–6 s of a walk on four legs: the three-legs meta-model "
            "recognising the loss and walking on",
            10,
            _leg_loss_tasks,
            _leg_loss_report,
        ),
        Study(
            "mirror_lateral_force",
            "the lateral force to the left (+3.5 N, trained) and to the right (−3.5 N): "
            "meta-trained with and without mirrored data",
            10,
            _mirror_tasks,
            _mirror_report,
        ),
        Study(
            "sampling_ablation",
            "constrained vs unconstrained action sampling (experts "
            "trained each way, same model budget)",
            20,
            _ablation_tasks,
            _ablation_report,
        ),
        Study(
            "velocity_tracking",
            "the 0.5 m/s expert following varying and random commands",
            10,
            _velocity_tasks,
            _velocity_report,
        ),
        Study(
            "planners",
            "CEM vs random shooting experts at equal model evaluations per step",
            10,
            _planner_tasks,
            _planner_report,
        ),
        Study(
            "table1",
            "Table I: four experts and the meta-trained model in four conditions",
            10,
            _table1_tasks,
            _table1_report,
        ),
        Study(
            "sequence",
            "the 20 s sequence: meta-trained vs the default expert",
            20,
            _sequence_tasks,
            _sequence_report,
        ),
        Study(
            "decreasing_friction",
            "friction 0.8 → 0.1 over 10 s: the friction meta-model vs the three friction experts",
            20,
            _decreasing_tasks,
            _decreasing_report,
        ),
        Study(
            "friction_sweep",
            "fixed friction 0.1 to 0.8 in 0.05 steps: the friction meta-model vs the three experts",
            3,
            _sweep_tasks,
            _sweep_report,
        ),
    ]
}


class EvaluationError(ValueError):
    """An unknown study or bad arguments."""


def evaluate(
    study_name: str,
    *,
    episodes: int | None = None,
    seed: int = 0,
    out: Path | None = None,
    workers: int = 1,
    duration_s: float | None = None,
    progress: bool = True,
    executor: str = "local",
    ray_address: str | None = None,
    rerun_rows: Sequence[str] = (),
) -> dict[str, Any]:
    """Runs the study's missing episodes and writes its report; returns its summary.

    `duration_s` shortens every episode (for quick checks; the paper's are 10 or 20 s).
    `executor` and `ray_address`: see `run_tasks`. `rerun_rows` (row labels, e.g.
    "meta-trained") runs those rows' episodes again, e.g. after their model was retrained.
    """
    if study_name not in STUDIES:
        raise EvaluationError(f"unknown study {study_name!r}; valid studies: {', '.join(STUDIES)}")
    study = STUDIES[study_name]
    episodes = study.default_episodes if episodes is None else episodes
    if episodes < 1 or workers < 1:
        raise EvaluationError("need --episodes >= 1 and --workers >= 1")
    if not 0 <= seed <= 1_000_000:  # the study's seeds are seed * 1000 + 10 000 + episode
        raise EvaluationError(f"--seed must be in [0, 1000000], got {seed}")
    _check_executor(executor)
    if duration_s is not None and not duration_s > 0:
        raise EvaluationError(f"--duration must be positive, got {duration_s}")
    out = out or Path("results") / study_name
    all_tasks = [
        dataclasses.replace(task, duration_s=duration_s or task.duration_s)
        for task in study.tasks(episodes, seed)
    ]
    rows_of_study = list(dict.fromkeys(task.row for task in all_tasks))
    unknown_rows = [row for row in rerun_rows if row not in rows_of_study]
    if unknown_rows:
        raise EvaluationError(
            f"no row {unknown_rows[0]!r} in study {study_name!r}; valid rows: "
            + ", ".join(rows_of_study)
        )
    (out / SERIES_DIR).mkdir(parents=True, exist_ok=True)
    table = EpisodeTable(out / "episodes.csv")
    rerun_keys = {task.key for task in all_tasks if task.row in rerun_rows}
    tasks = [t for t in all_tasks if t.key in rerun_keys or t.key not in table.done_keys]
    _check_controllers({task.controller for task in tasks})  # before anything is removed
    if rerun_keys:
        table.remove(rerun_keys)
        for key in rerun_keys:
            (out / SERIES_DIR / series_file_name(key)).unlink(missing_ok=True)
    start = time.perf_counter()
    run_tasks(
        tasks,
        workers=workers,
        series_dir=out / SERIES_DIR,
        done=table.append,
        progress=progress,
        executor=executor,
        ray_address=ray_address,
    )
    wall_time = time.perf_counter() - start
    wanted = {task.key for task in all_tasks}
    rows = [row for row in table.rows if row["key"] in wanted]
    body, summary = study.report(rows, out)
    if executor == "local":
        where = f"{workers} local worker process(es)"
    else:
        where = f"Ray at {ray_address}" if ray_address else f"a local Ray of {workers} CPU(s)"
    summary["wall_time_s_this_run"] = wall_time
    summary["episodes_run_this_run"] = len(tasks)
    report = (
        f"# Study `{study_name}`\n\n{study.description}.\n\n"
        f"{episodes} episodes per cell, seeds from {seed}; success = the whole episode "
        "without |roll| or |pitch| > π/4. Produced by\n\n"
        f"    python -m drake_metaloco.evaluate --study {study_name} --episodes {episodes} "
        f"--seed {seed} --out {out}\n\n{body}\n\n"
        f"{_speed_section(out)}"
        + (
            f"This run: {len(tasks)} episodes in {wall_time:.0f} s on {where}.\n"
            if tasks
            else f"All {len(all_tasks)} episodes were in `episodes.csv` already; none ran now.\n"
        )
    )
    (out / "report.md").write_text(report)
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=2) + "\n")
    if duration_s is None:
        command = (
            f"python -m drake_metaloco.evaluate --study {study_name} --episodes "
            f"{episodes} --seed {seed}"
        )
        for controller in study.records_evaluation_of:
            record_evaluation(controller, command, summary)
    return summary


SPEED_FILE = "speed.json"


def _speed_section(out: Path) -> str:
    """The study's wall times by executor, where `benchmarks/study_speed.py` measured them."""
    path = out / SPEED_FILE
    if not path.is_file():
        return ""
    speed = json.loads(path.read_text())
    lines = [
        "## Wall time on this machine",
        "",
        f"The whole study ({speed['episodes']} episodes), measured by "
        f"`{speed['command']}` on {speed['machine']}, {speed['date']}:",
        "",
        "| executor | CPUs | wall time | speed-up | episode time / wall time | "
        "same rows as 1 worker |",
        "|---|---|---|---|---|---|",
    ]
    base = speed["runs"][0]["wall_time_s"]
    for run in speed["runs"]:
        episode_time = run.get("episode_time_s")
        parallel = f"{episode_time / run['wall_time_s']:.2f}" if episode_time else "—"
        lines.append(
            f"| {run['label']} | {run['cpus']} | {run['wall_time_s'] / 60:.1f} min | "
            f"{base / run['wall_time_s']:.2f}× | {parallel} | "
            f"{'yes' if run['identical'] else 'NO'} |"
        )
    lines += [
        "",
        "Speed-up: the 1-worker wall time over this one. Episode time / wall time: the "
        "episodes' own wall times summed, over the run's wall time (how many episodes ran "
        "at once, on average; unlike the speed-up it does not depend on how fast the "
        "machine was at the hour of each run).",
    ]
    if speed.get("remark"):
        lines += ["", speed["remark"]]
    return "\n".join(lines) + "\n\n"


def record_evaluation(controller: str, command: str, summary: dict[str, Any]) -> None:
    """Writes a study's figures into a shipped model's metadata (`expert.json`)."""
    from drake_metaloco.blocks.controllers.mpc import EXPERT_CONFIG_FILE, resolve_expert

    if not controller.startswith("expert:"):
        return
    try:
        path = resolve_expert(controller.removeprefix("expert:")) / EXPERT_CONFIG_FILE
    except FileNotFoundError:
        return
    values = json.loads(path.read_text()) if path.is_file() else {}
    values["evaluation"] = {"command": command, "summary": _json_safe(summary)}
    path.write_text(json.dumps(values, indent=2) + "\n")


def _check_controllers(controllers: set[str]) -> None:
    """Fails before any episode runs if a controller cannot be built."""
    from drake_metaloco.blocks.controllers import make_controller

    for controller in sorted(controllers):
        make_controller(controller)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--study", help="the study to run (see --list)")
    parser.add_argument("--list", action="store_true", help="list the studies and exit")
    parser.add_argument("--episodes", type=int, help="episodes per cell (default: the paper's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="output directory (default results/STUDY)")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--duration", type=float, help="shorten every episode (seconds)")
    parser.add_argument(
        "--executor",
        default="local",
        help="local (worker processes) or ray (Ray tasks; see --ray-address)",
    )
    parser.add_argument(
        "--rerun",
        nargs="+",
        default=(),
        metavar="ROW",
        help="run these rows' episodes again (row labels as in the report, e.g. "
        "'meta-trained'), e.g. after retraining their model",
    )
    parser.add_argument(
        "--ray-address",
        help="an existing Ray cluster, e.g. ray://head:10001 or auto (default: start a local "
        "Ray with --workers CPUs)",
    )
    args = parser.parse_args(argv)
    if args.list:
        for study in STUDIES.values():
            print(f"{study.name:20s} {study.description} ({study.default_episodes} episodes)")
        return 0
    if not args.study:
        parser.error("--study is required (or --list)")
    try:
        evaluate(
            args.study,
            episodes=args.episodes,
            seed=args.seed,
            out=args.out,
            workers=args.workers,
            duration_s=args.duration,
            executor=args.executor,
            ray_address=args.ray_address,
            rerun_rows=args.rerun,
        )
    except (EvaluationError, ScenarioError, ControllerError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = args.out or Path("results") / args.study
    print((out / "report.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
