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
import functools
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from drake_metaloco.blocks.controllers import (
    DEFAULT_TORCH_THREADS,
    ControllerError,
    set_torch_threads,
)
from drake_metaloco.programs.artifacts import (
    FINISHED_MODEL_FILES,
    OutputError,
    atomic_write_text,
    check_output_folder,
    interrupted,
    json_text,
    output_lock,
    refuse_finished,
)
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import (  # noqa: F401 (default_output: its users')
    default_output,
    output_path,
    outputs_refused,
    study_outputs,
)
from drake_metaloco.scenario import ScenarioError, check_duration
from drake_metaloco.studies.registry import STUDIES, get_study, seeds
from drake_metaloco.studies.runner import (
    SERIES_DIR,
    EpisodeTask,
    EvaluationError,
    check_counts,
    check_executor,
    run_tasks,
    series_file_name,
)
from drake_metaloco.studies.table import EpisodeTable, interrupted_study_line, study_interrupts

SPEED_FILE = "speed.json"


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
    threads: int | None = None,
) -> dict[str, Any]:
    """Runs the study's missing episodes and writes its report; returns its summary, with
    the folder it wrote as "out".

    `duration_s` shortens every episode (for quick checks; the paper's are 10 or 20 s).
    `executor` and `ray_address`: see `run_tasks`. `rerun_rows` (row labels, e.g.
    "meta-trained", or one cell as "ROW|COLUMN", e.g. "meta-trained|front_right") runs
    those rows' or cells' episodes again, e.g. after their model was retrained.
    `threads`: torch threads per worker (None: the threading rule's one).
    """
    study = get_study(study_name)
    episodes = study.default_episodes if episodes is None else episodes
    check_counts(episodes, workers)  # before the tasks are made
    if not 0 <= seed <= 1_000_000:  # the study's seeds are seed * 1000 + 10 000 + episode
        raise EvaluationError(f"--seed must be in [0, 1000000], got {seed}")
    check_executor(executor, ray_address)  # an unreachable cluster: refused, not waited on
    set_torch_threads(threads)  # checked (the rule's message), and this process's too
    if duration_s is not None:
        check_duration(duration_s, "--duration")  # a scenario's bounds
    options = {"study": study_name, "episodes": episodes, "seed": seed, "duration_s": duration_s}
    out = out or default_output(study_name, episodes, seed, duration_s, study.default_episodes)
    check_output_folder(out)
    refuse_finished(out, files=FINISHED_MODEL_FILES, instead="choose another --out")
    if not (out / OPTIONS_FILE).is_file():  # a report, but not a study's: a benchmark's
        refuse_finished(out, files=("report.md",), instead="choose another --out")
    run_episodes = functools.partial(
        run_tasks,
        workers=workers,
        progress=progress,
        executor=executor,
        ray_address=ray_address,
        threads=threads,
    )
    if executor == "local":
        where = f"{workers} local worker process(es)"
    else:
        where = f"Ray at {ray_address}" if ray_address else f"a local Ray of {workers} CPU(s)"
    with output_lock(out), study_interrupts(out):  # one study run per folder at a time
        return _evaluate_in(study, out, options, rerun_rows, run_episodes, where)


def _evaluate_in(
    study: Any,
    out: Path,
    options: dict[str, Any],
    rerun_rows: Sequence[str],
    run_episodes: Callable[..., None],
    where: str,
) -> dict[str, Any]:
    """`evaluate` in the folder it holds: `run_episodes` is `run_tasks` on the executor
    that `where` names."""
    _check_same_options(out, options)
    all_tasks = _study_tasks(study, options, rerun_rows)
    check_episode_rows(out / "episodes.csv")
    table = EpisodeTable(out / "episodes.csv")
    rerun_keys = {task.key for task in all_tasks if _is_rerun(task, rerun_rows)}
    tasks = [t for t in all_tasks if t.key in rerun_keys or t.key not in table.done_keys]
    if not tasks and (out / "summary.json").is_file():
        # Nothing new: a finished study (the shipped results/ too) stays byte for byte.
        saved = _read_json(out / "summary.json")
        return saved | {"episodes_run_this_run": 0, "unchanged": True, "out": str(out)}
    (out / SERIES_DIR).mkdir(parents=True, exist_ok=True)
    options_text = json_text(options)
    if not (out / OPTIONS_FILE).is_file() or (out / OPTIONS_FILE).read_text() != options_text:
        atomic_write_text(out / OPTIONS_FILE, options_text)
    _check_controllers(tasks)  # before anything is removed
    if rerun_keys:
        table.remove(rerun_keys)
        for key in rerun_keys:
            (out / SERIES_DIR / series_file_name(key)).unlink(missing_ok=True)
    start = time.perf_counter()
    run_episodes(tasks, series_dir=out / SERIES_DIR, done=table.append)
    wall_time = time.perf_counter() - start
    wanted = {task.key for task in all_tasks}
    rows = [row for row in table.rows if row["key"] in wanted]
    this_run = (
        f"This run: {len(tasks)} episodes in {wall_time:.0f} s on {where}.\n"
        if tasks
        else f"All {len(all_tasks)} episodes were in `episodes.csv` already; none ran now.\n"
    )
    summary = _write_report(study, out, options, rows, this_run)
    summary["wall_time_s_this_run"] = wall_time
    summary["episodes_run_this_run"] = len(tasks)
    atomic_write_text(out / "summary.json", json_text(summary))
    return summary | {"out": str(out)}


#: Between a row and a column in a cell to run again, "ROW|COLUMN".
CELL_SEPARATOR = "|"


def _cell_of(task: EpisodeTask) -> str:
    """The task's cell as `--rerun` names one, "ROW|COLUMN"."""
    return f"{task.row}{CELL_SEPARATOR}{task.column}"


def _is_rerun(task: EpisodeTask, rerun: Sequence[str]) -> bool:
    """Whether `task` is in a row or a cell ("ROW|COLUMN") of `rerun`."""
    return task.row in rerun or _cell_of(task) in rerun


def _study_tasks(
    study: Any, options: dict[str, Any], rerun_rows: Sequence[str]
) -> list[EpisodeTask]:
    """The study's episodes for these options (`duration_s` shortens each); an
    EvaluationError for a row to run again that the study does not have."""
    all_tasks = [
        dataclasses.replace(task, duration_s=options["duration_s"] or task.duration_s)
        for task in study.tasks(options["episodes"], options["seed"])
    ]
    rows_of_study = list(dict.fromkeys(task.row for task in all_tasks))
    cells_of_study = {_cell_of(task) for task in all_tasks}
    unknown_rows = [
        row for row in rerun_rows if row not in rows_of_study and row not in cells_of_study
    ]
    if unknown_rows:
        raise EvaluationError(
            f"no row or cell {unknown_rows[0]!r} in study {options['study']!r} (a cell is "
            f"ROW{CELL_SEPARATOR}COLUMN); valid rows: " + ", ".join(rows_of_study)
        )
    return all_tasks


def _write_report(
    study: Any, out: Path, options: dict[str, Any], rows: list[dict[str, Any]], this_run: str
) -> dict[str, Any]:
    """Writes `report.md` of the study's episode rows, ending in `this_run` (what ran now
    and where); returns the study's summary of them."""
    study_name, episodes, seed, duration_s = (
        options[key] for key in ("study", "episodes", "seed", "duration_s")
    )
    body, summary = study.report(rows, out)
    report = (
        f"# Study `{study_name}`\n\n{study.description}.\n\n"
        f"{_episodes_line(episodes, seed, duration_s)} Success = the whole episode "
        "without |roll| or |pitch| > π/4. Produced by\n\n"
        f"    python -m drake_metaloco.evaluate --study {study_name} --episodes {episodes} "
        f"--seed {seed}{f' --duration {duration_s:g}' if duration_s else ''} --out {out}\n\n"
        f"{body}\n\n"
        f"{_speed_section(out)}"
        f"{this_run}"
    )
    atomic_write_text(out / "report.md", report)
    return summary


def _episodes_line(episodes: int, seed: int, duration_s: float | None) -> str:
    """How many episodes each cell holds, their seeds, and a shortened run said as such."""
    first, last = seeds(seed, episodes)[0], seeds(seed, episodes)[-1]
    cells = "1 episode per cell" if episodes == 1 else f"{episodes} episodes per cell"
    seed_text = f"seed {first}" if episodes == 1 else f"seeds {first}–{last}"
    line = f"{cells}, {seed_text}."
    if duration_s:
        line += (
            f" **Shortened run:** episodes of {duration_s:g} s, not the scenarios' own "
            "(the paper's figures are of 10 s episodes)."
        )
    return line


OPTIONS_FILE = "study.json"


def _check_same_options(out: Path, options: dict[str, Any]) -> None:
    """A folder holds one study run with one set of options: refuse to mix in another."""
    path = out / OPTIONS_FILE
    if not path.is_file():
        if (out / "episodes.csv").is_file():
            raise EvaluationError(
                f"{out} holds episodes but no {OPTIONS_FILE}: it was not written by this "
                "command; choose another --out"
            )
        return
    saved = _read_json(path)
    # More episodes per cell extend a run (the done ones are skipped); anything else
    # would mix other episodes into its table or rewrite its report with a part of it.
    changed = ", ".join(
        f"{key} {saved.get(key)!r} there, {value!r} now"
        for key, value in options.items()
        if saved.get(key) != value and not (key == "episodes" and value > saved.get(key, 0))
    )
    if changed:
        raise EvaluationError(
            f"{out} holds a run with other options ({changed}); its results stay as they "
            "are: choose another --out, or leave --out out for a folder of these options"
        )


def _read_json(path: Path) -> dict[str, Any]:
    """The mapping a study's JSON file holds; an EvaluationError naming it if it is
    unreadable or damaged (the folder is then left as it is)."""
    try:
        values = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        values = error
    if not isinstance(values, dict):
        raise EvaluationError(
            f"{path} is damaged ({values}); its study is left as it is: remove the file to "
            "run the study again there, or choose another --out"
        )
    return values


def check_episode_rows(path: Path) -> None:
    """Raises EvaluationError naming the line of `path` (episodes.csv) that is not a
    whole episode row: a field missing or added, a seed that is not one, a key that is
    not its row's. A damaged row is never dropped here: which episode it was is
    not known, and the rows are results. (A torn last row, a kill's, the table drops.)"""
    if not path.is_file():
        return
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise EvaluationError(f"cannot read {path}: {error}") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    reader = csv.reader(text.splitlines(keepends=True))
    header = next(reader, None)
    if header is None:
        return
    for fields in reader:
        problem = _row_problem(dict(zip(header, fields, strict=False)), len(fields), len(header))
        if problem:
            raise EvaluationError(
                f"{path} line {reader.line_num} is damaged ({problem}); remove that line "
                "(its episode then runs again) or choose another --out"
            )


def _row_problem(row: dict[str, str], count: int, expected: int) -> str | None:
    if count != expected:
        return f"{count} fields, the header has {expected}"
    try:
        key = f"{row['row']}|{row['column']}|{int(row['seed'])}"
    except (KeyError, ValueError):
        return f"seed {row.get('seed')!r} is not an integer"
    if row.get("key") != key:
        return f"key {row.get('key')!r} is not its row's {key!r}"
    return None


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


def _check_controllers(tasks: Sequence[EpisodeTask]) -> None:
    """Fails before any episode runs if a controller cannot be built for the robot of a
    scenario it runs in (a missing model: a ControllerError naming it)."""
    from drake_metaloco.blocks.controllers import make_controller
    from drake_metaloco.robots import robot_description
    from drake_metaloco.scenario import load_scenario

    robots = {
        (scenario, text): load_scenario(scenario, text=text or None).robot
        for scenario, text in {(task.scenario, task.scenario_text) for task in tasks}
    }
    for controller, robot in sorted(
        {(task.controller, robots[task.scenario, task.scenario_text]) for task in tasks}
    ):
        make_controller(controller, robot=robot_description(robot))


def main(argv: list[str] | None = None) -> int:
    parser = ProgramParser(
        module=__name__, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--study", help="the study to run (see --list)")
    parser.add_argument("--list", action="store_true", help="list the studies and exit")
    parser.add_argument("--episodes", type=int, help="episodes per cell (default: the paper's)")
    parser.add_argument(
        "--seed", type=int, default=0, help="episode seeds start at 10000 + 1000 × SEED"
    )
    parser.add_argument(
        "--out",
        type=output_path,
        help="output directory (default results/STUDY, or results/STUDY-OPTIONS for other "
        "--episodes/--seed/--duration)",
    )
    workers = min(2, os.cpu_count() or 1)
    parser.add_argument(
        "--workers", type=int, default=workers, help=f"episodes run at once (default {workers})"
    )
    parser.add_argument("--duration", type=float, help="shorten every episode (seconds)")
    parser.add_argument(
        "--threads",
        type=int,
        default=DEFAULT_TORCH_THREADS,
        help=f"torch threads per worker (default {DEFAULT_TORCH_THREADS}, the threading rule)",
    )
    parser.add_argument(
        "--executor",
        default="local",
        help="local (worker processes), ray (Ray tasks on a local Ray of --workers CPUs) or "
        "ray:ADDRESS (an existing Ray cluster, e.g. ray:auto or ray:ray://head:10001)",
    )
    parser.add_argument(
        "--rerun",
        nargs="+",
        default=(),
        metavar="ROW",
        help="run these rows' episodes again (row labels as in the report, e.g. "
        "'meta-trained'), or one cell's as 'ROW|COLUMN' (e.g. 'meta-trained|front_right'), "
        "e.g. after retraining their model",
    )
    args = parser.parse_args(argv)
    # Its folder's lock checks it can be written, after the threads are set.
    if outputs_refused(parser, args, {"--out": study_outputs(args.study)}, writable=False):
        return 2
    if args.list:
        for study in STUDIES.values():
            print(f"{study.name:20s} {study.description} ({study.default_episodes} episodes)")
        return 0
    if not args.study:
        parser.error("--study is required (or --list)")
    try:
        summary = evaluate(
            args.study,
            episodes=args.episodes,
            seed=args.seed,
            out=args.out,
            workers=args.workers,
            duration_s=args.duration,
            executor=args.executor.partition(":")[0],
            ray_address=args.executor.partition(":")[2] or None,
            rerun_rows=args.rerun,
            threads=args.threads,
        )
    except (EvaluationError, ScenarioError, ControllerError, OutputError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as interrupt:
        return interrupted(interrupted_study_line(interrupt))
    print((Path(summary["out"]) / "report.md").read_text())
    if summary.get("unchanged"):
        print(f"nothing new ran: {summary['out']} is left as it was", file=sys.stderr)
    return 0
