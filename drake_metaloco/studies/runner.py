"""Running a study's episodes: the task, one episode, and the local and Ray executors."""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import os
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from drake_metaloco.programs.artifacts import atomic_write_file, safe_file_name

SERIES_DIR = "series"


class EvaluationError(ValueError):
    """An unknown study or bad arguments."""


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
    return f"{safe_file_name(key)}.npz"


def task_fields(row: dict[str, Any]) -> dict[str, Any]:
    """The `EpisodeTask` fields of an `episodes.csv` row."""
    names = {field.name for field in dataclasses.fields(EpisodeTask)}
    fields = {k: row[k] for k in names if k in row}
    fields["seed"] = int(fields["seed"])
    fields["scenario_text"] = fields.get("scenario_text") or ""
    return fields


def series_of(row: dict[str, Any], out: Path) -> dict[str, np.ndarray] | None:
    """The time series an episode row kept in the study's `out`, or None."""
    file = out / SERIES_DIR / EpisodeTask(**task_fields(row)).series_name
    if not file.is_file():
        return None
    try:  # arrays only: a pickled object in the file is refused, never run
        with np.load(file, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except (OSError, ValueError, EOFError) as error:
        raise EvaluationError(f"{file}: not a readable series file ({error})") from None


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
    from drake_metaloco.robots import robot_description
    from drake_metaloco.scenario import load_scenario

    cache_key = (task.controller, task.scenario, task.scenario_text)
    if cache_key not in _RUNNERS:
        scenario = load_scenario(task.scenario, text=task.scenario_text or None)
        robot = robot_description(scenario.robot)
        systems = MakeScenarioDiagram(scenario, make_controller(task.controller, robot=robot))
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


def _init_worker(threads: int | None = None) -> None:
    from drake_metaloco.blocks.controllers import set_torch_threads

    set_torch_threads(threads)  # per worker process: the threading rule, one by default


def _init_pool_worker(main_pid: int, threads: int | None = None) -> None:
    # Ctrl-C is the main process's to handle: it terminates the pool, workers stay quiet.
    # (It was blocked from before the fork: one sent since is dropped here, not raised.)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # A worker whose main process is gone ends without a word: a result it cannot send
    # (a broken pipe) would otherwise print a traceback per worker.
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    _end_with(main_pid)
    _init_worker(threads)


def _end_with(main_pid: int) -> None:
    """Has the kernel end this worker (SIGTERM, silent) when the main process dies, kill -9
    included: else it waits for tasks for ever on a queue its sibling holds open (Linux;
    elsewhere a no-op)."""
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != main_pid:  # it died before the call
        os._exit(0)


def _call_in_worker(function: Callable[[Any], Any], item: Any, threads: int | None = None) -> Any:
    _init_worker(threads)
    return function(item)


EXECUTORS = ("local", "ray")
#: Episodes per cell: a cell's seeds are 1000 apart per --seed (`registry.seeds`), so more
#: would repeat the next seed's episodes (and 10⁹ of them fill the memory with tasks).
MAX_EPISODES = 1000
#: Seconds a Ray cluster's address has to answer before `evaluate` gives up on it (Ray
#: itself retries for minutes), Ray's import in a probe process included.
RAY_CONNECT_TIMEOUT_S = 20.0
RAY_MISSING = "--executor ray needs Ray: pip install 'drake_metaloco[ray]'"


def check_counts(episodes: int, workers: int) -> None:
    """An EvaluationError naming the flag and its range unless 1 <= episodes <=
    MAX_EPISODES and workers >= 1."""
    if not 1 <= episodes <= MAX_EPISODES:
        raise EvaluationError(f"--episodes must be in [1, {MAX_EPISODES}], got {episodes}")
    if workers < 1:
        raise EvaluationError(f"--workers must be at least 1, got {workers}")


def check_executor(executor: str, address: str | None = None) -> None:
    """An EvaluationError for an unknown executor, or a Ray cluster `address` that does
    not answer within RAY_CONNECT_TIMEOUT_S (before any work: Ray itself waits on it)."""
    if executor not in EXECUTORS:
        raise EvaluationError(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if executor == "ray" and importlib.util.find_spec("ray") is None:
        raise EvaluationError(RAY_MISSING)
    if executor == "ray" and address:
        if address != "auto":  # a port nothing listens on: refused at once
            check_reachable(address, RAY_CONNECT_TIMEOUT_S)
        check_ray_connects(address, RAY_CONNECT_TIMEOUT_S)


def check_ray_connects(address: str, timeout_s: float) -> None:
    """An EvaluationError unless `ray.init(address)` succeeds within `timeout_s`, tried in
    a process of its own that is killed at the timeout (a listening port that is no Ray
    cluster, e.g. a proxy's, makes `ray.init` wait for minutes)."""
    import subprocess

    code = (
        "import sys, ray; ray.init(address=sys.argv[1], log_to_driver=False, "
        "include_dashboard=False, configure_logging=False); ray.shutdown()"
    )
    try:
        result = subprocess.run(
            [sys.executable, "-c", code, address],
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
    except subprocess.TimeoutExpired:
        raise EvaluationError(
            f"cannot reach the Ray cluster at {address} within {timeout_s:g} s (no answer)"
        ) from None
    if result.returncode != 0:
        lines = result.stderr.strip().splitlines() or ["no message"]
        raise EvaluationError(f"cannot reach the Ray cluster at {address}: {lines[-1][:300]}")


def check_reachable(address: str, timeout_s: float) -> None:
    """An EvaluationError unless a TCP connection to `address` (HOST:PORT, or
    ray://HOST:PORT) opens within `timeout_s`, name lookup included."""
    import concurrent.futures
    import socket

    host, colon, port = address.removeprefix("ray://").rpartition(":")
    if not colon or not host or not port.isdigit():
        raise EvaluationError(
            f"--executor ray:ADDRESS needs HOST:PORT, ray://HOST:PORT or auto, got {address!r}"
        )
    pool = concurrent.futures.ThreadPoolExecutor(1)  # a name lookup has no timeout of its own
    connect = pool.submit(socket.create_connection, (host.strip("[]"), int(port)), timeout_s)
    try:
        connect.result(timeout=timeout_s).close()
    except (OSError, concurrent.futures.TimeoutError) as error:
        reason = str(error) or type(error).__name__
        raise EvaluationError(
            f"cannot reach the Ray cluster at {address} within {timeout_s:g} s ({reason})"
        ) from None
    finally:
        pool.shutdown(wait=False)


def map_unordered(
    function: Callable[[Any], Any],
    items: list[Any],
    *,
    workers: int,
    executor: str = "local",
    ray_address: str | None = None,
    threads: int | None = None,
) -> Iterator[Any]:
    """Yields `function(item)` for each item as it finishes, on the study runner's pool.

    `local`: on `workers` processes of this machine (1: in this process). `ray`: as Ray
    tasks of one CPU each, on the cluster at `ray_address`, or on a local Ray of
    `workers` CPUs when it is None. Each worker gives torch `threads` threads (None: the
    threading rule's one). `function` must be importable by name (a module's function).
    """
    check_executor(executor)
    if not items:
        return
    if executor == "ray":
        yield from _ray_results(
            function, items, workers=workers, address=ray_address, threads=threads
        )
    elif workers <= 1:
        _init_worker(threads)
        for item in items:
            yield function(item)
    else:
        import multiprocessing

        context = multiprocessing.get_context("fork")
        with contextlib.ExitStack() as stack:
            # Ctrl-C held while the pool starts: its workers are forked ignoring it, and
            # the main process gets it once the pool is there to terminate on the way out.
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            try:
                pool = stack.enter_context(
                    context.Pool(workers, _init_pool_worker, initargs=(os.getpid(), threads))
                )
            finally:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
            yield from pool.imap_unordered(function, items)


def run_tasks(
    tasks: list[EpisodeTask],
    *,
    workers: int,
    series_dir: Path,
    done: Callable[[dict[str, Any]], None],
    progress: bool = True,
    executor: str = "local",
    ray_address: str | None = None,
    threads: int | None = None,
) -> None:
    """Runs tasks on `map_unordered`'s executors and calls `done` with each row as it
    finishes. Every episode is seeded and single-threaded, so the rows do not depend on
    the executor or the number of workers."""
    check_executor(executor)
    if not tasks:
        return
    bar = tqdm(total=len(tasks), disable=not progress, unit="episode", file=sys.stderr)
    try:
        results = map_unordered(
            run_task,
            tasks,
            workers=workers,
            executor=executor,
            ray_address=ray_address,
            threads=threads,
        )
        for row, series in results:
            if series is not None:
                _write_series(series_dir / series_file_name(row["key"]), series)
            done(row)
            bar.update(1)
    finally:
        bar.close()  # before an interruption's line, not after it


def _ray_results(
    function: Callable[[Any], Any],
    items: list[Any],
    *,
    workers: int,
    address: str | None,
    threads: int | None = None,
) -> Iterable[Any]:
    """Yields results as Ray finishes them; starts (and stops) a local Ray if needed."""
    try:
        import ray
    except ImportError:
        raise EvaluationError(RAY_MISSING) from None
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
        remote = ray.remote(num_cpus=1, max_retries=2)(_call_in_worker)
        pending = [remote.remote(function, item, threads) for item in items]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started_here:
            ray.shutdown()


def _write_series(path: Path, series: dict[str, np.ndarray]) -> None:
    """Writes a series file atomically: a study interrupted mid-write leaves none."""
    atomic_write_file(path, lambda temporary: np.savez_compressed(temporary, **series))
