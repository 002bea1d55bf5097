"""The MPC step at equal model rows: our planners and mbrl-lib's, 1 and 2 torch threads,
idle and beside one busy process.

    python benchmarks/mpc_speed.py [--expert default] [--rows 2000] [--repeats 3]

Every row drives the shipped expert's forward model in the MPC LeafSystem of a
default-scenario episode (`--steps` 50 Hz steps) and reports the median step time.
The rows: the expert's shipped planner, then random shooting, CEM and iCEM at about
`--rows` model rows per step (horizon `--horizon`), and mbrl-lib's `CEMOptimizer` and
`ICEMOptimizer` at the same rows when mbrl-lib is installed (see
benchmarks/mbrl_comparison.py). Each cell is measured `--repeats` times, the cells of a
row interleaved with the other rows' (so the machine's drift falls on all alike), and
the median kept. "busy" runs one other process spinning on a core
for the whole cell: the load the threading rule (README) is about. Then the meta
controller's adapter + MPC, and the expert's training wall time.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import statistics
import subprocess
import sys
from collections.abc import Callable, Iterator

import torch

from drake_metaloco.blocks.controllers.mpc import MpcController, load_expert, resolve_expert
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning.planning.mpc_config import MpcConfig
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.scenario import load_scenario


@contextlib.contextmanager
def busy_process(busy: bool) -> Iterator[None]:
    """One other process spinning on a core while the block runs (if `busy`)."""
    if not busy:
        yield
        return
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield
    finally:
        spinner.kill()
        spinner.wait()


def step_ms(make_controller: Callable[[], MpcController], steps: int, scenario: str) -> float:
    controller = make_controller()
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario(scenario), controller))
    runner.run(duration_s=steps * 0.02, seed=0, stop_on_fall=False)
    times = controller.step_times_ms(
        controller.GetMyContextFromRoot(runner.simulator.get_context())
    )
    return statistics.median(times[1:])  # the first step builds the warm start


def _with(shipped: MpcConfig, planner: str, options: dict) -> MpcConfig:
    return dataclasses.replace(shipped, planner=planner, planner_options=options)


def configurations(model, shipped: MpcConfig, rows: int, horizon: int) -> list:
    iterations = 2
    per_iteration = max(2, rows // (horizon * iterations))
    rows_list = [
        (f"shipped: {shipped.planner} {shipped.planner_options}", shipped),
        (
            "random shooting",
            _with(
                shipped, "random_shooting", {"num_sequences": rows // horizon, "horizon": horizon}
            ),
        ),
        (
            "CEM",
            _with(
                shipped,
                "cem",
                {"population": per_iteration, "iterations": iterations, "horizon": horizon},
            ),
        ),
        (
            "iCEM",
            _with(
                shipped,
                "icem",
                {"population": per_iteration, "iterations": iterations, "horizon": horizon},
            ),
        ),
    ]
    made = [
        (label, lambda config=config: MpcController(model, config)) for label, config in rows_list
    ]
    try:
        import mbrl.planning  # noqa: F401
        from mbrl_comparison import MbrlMpcController
    except ImportError:
        print("mbrl-lib not installed: no mbrl-lib rows (see benchmarks/mbrl_comparison.py)")
        return made
    for label, name in (("mbrl-lib CEMOptimizer", "cem"), ("mbrl-lib ICEMOptimizer", "icem")):
        config = _with(
            shipped,
            name,
            {"population": per_iteration, "iterations": iterations, "horizon": horizon},
        )
        made.append(
            (
                label,
                lambda config=config, name=name: MbrlMpcController(
                    model, config, name, per_iteration
                ),
            )
        )
    return made


def meta_row(meta: str, steps: int, busy: bool) -> None:
    from drake_metaloco.blocks.controllers import make_controller

    try:
        controller = make_controller(f"meta:{meta}")
    except ValueError:
        print(f"no meta-trained model {meta!r}: no adapter row")
        return
    with busy_process(busy):
        runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("sequence"), controller))
        runner.run(duration_s=steps * 0.02, seed=0, stop_on_fall=False)
    root = runner.simulator.get_context()
    mpc_times = controller.mpc.step_times_ms(controller.mpc.GetMyContextFromRoot(root))
    adapter_log = controller.adapter.step_log(controller.adapter.GetMyContextFromRoot(root))
    adapter_times = [entry[2] for entry in adapter_log]
    together = [a + m for a, m in zip(adapter_times, mpc_times, strict=True)][1:]
    config = controller.mpc.config
    print(
        f"meta controller ({meta}: {config.planner} {config.planner_options}, K = "
        f"{controller.adapter.window}, {controller.adapter.inner_steps} inner steps; "
        f"{torch.get_num_threads()} thread, {'busy' if busy else 'idle'}): adapter "
        f"{statistics.median(adapter_times[1:]):.1f} ms, MPC {statistics.median(mpc_times[1:]):.1f}"
        f" ms, adapter + MPC {statistics.median(together):.1f} ms per 50 Hz step"
    )


def main() -> None:
    parser = ProgramParser(prog="python benchmarks/mpc_speed.py", description=__doc__)
    parser.add_argument("--expert", default="default")
    parser.add_argument("--rows", type=int, default=2000, help="model rows per step")
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3, help="measurements per cell")
    parser.add_argument("--steps", type=int, default=60, help="50 Hz steps per measurement")
    parser.add_argument("--meta", default="four_conditions", help="meta-trained model")
    args = parser.parse_args()
    try:
        directory = resolve_expert(args.expert)
    except FileNotFoundError:
        parser.error(f"--expert: no expert {args.expert!r} (a shipped name or a folder)")
    model, shipped = load_expert(directory)
    print(
        f"expert {directory.name}, torch {torch.__version__}, median step of {args.steps} "
        f"steps, {args.repeats} repeats"
    )
    cells = [(threads, busy) for threads in (1, 2) for busy in (False, True)]
    header = " ".join(f"{t} thr {'busy' if b else 'idle'}".rjust(11) for t, b in cells)
    print(f"{'planner':58s} {'rows/step':>9s} {header}")
    rows_made = configurations(model, shipped, args.rows, args.horizon)
    # Interleaved: every repeat of a cell measures every row in turn, so this machine's
    # drift from minute to minute falls on all rows alike.
    times = {(label, cell): [] for label, _ in rows_made for cell in cells}
    for threads, busy in cells:
        torch.set_num_threads(threads)
        with busy_process(busy):
            for _ in range(args.repeats):
                for label, make in rows_made:
                    times[(label, (threads, busy))].append(step_ms(make, args.steps, "default"))
    for label, make in rows_made:
        medians = [statistics.median(times[(label, cell)]) for cell in cells]
        rows = make().model_evaluations_per_step or make_probe_rows(make)
        cells_text = " ".join(f"{m:9.1f}ms" for m in medians)
        print(
            f"{label:58s} {rows:9d} {cells_text}   busy/idle 1 thr "
            f"{medians[1] / medians[0]:.2f}×, 2 thr {medians[3] / medians[2]:.2f}×"
        )
    torch.set_num_threads(1)
    for busy in (False, True):
        meta_row(args.meta, args.steps, busy)

    log_path = directory / "training_log.csv"
    if log_path.is_file():
        with log_path.open() as file:
            rows = list(csv.DictReader(file))
        mpc = [r for r in rows if r["controller"] == "mpc"]
        per_episode = [float(r["episode_wall_time_s"]) for r in mpc]
        total = float(rows[-1]["total_wall_time_s"])
        print(
            f"training: {len(rows)} episodes ({len(mpc)} MPC), {total / 60:.1f} min in all; "
            f"MPC episode median {statistics.median(per_episode):.1f} s"
        )


def make_probe_rows(make: Callable[[], MpcController]) -> int:
    controller = make()
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), controller))
    runner.run(duration_s=0.1, seed=0, stop_on_fall=False)
    return controller.model_evaluations_per_step


if __name__ == "__main__":
    main()
