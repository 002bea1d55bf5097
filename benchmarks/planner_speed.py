"""Planner step time against bare batched MLP forward passes of the same rows.

    python benchmarks/planner_speed.py [--threads 1 2] [--repeats 40]

For each planner the baseline is the same number of forward passes of the same batch size
through a plain ``nn.Sequential`` of the model's layers on ready-made inputs: what the
model evaluations alone cost. The difference is the planner's overhead (sampling,
projection, reward, bookkeeping). Measurements are interleaved, so a busy machine slows
planner and baseline alike; medians are reported. The process's CPU time per call is
reported too: with one thread it is what the wall time would be on an idle machine, which
helps on a shared one.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from drake_metaloco.blocks.observation import OBSERVATION_SIZE as SPOTMICRO_STATE_DIM
from drake_metaloco.blocks.observation import REWARD_INDICES
from drake_metaloco.learning.models.forward_model import ForwardModel, ForwardModelConfig
from drake_metaloco.learning.planning import make_planner
from drake_metaloco.learning.planning.reward import WalkingReward
from drake_metaloco.learning.planning.sampling import ConstrainedActionSampler
from drake_metaloco.programs.cli import ProgramParser, thread_count

ACTION_DIM = 12
#: The authors' per-leg action box (shoulder, leg, foot), four legs.
LOWER = np.tile([-0.1, 0.4, -1.2], 4)
UPPER = np.tile([0.1, 0.8, -0.8], 4)

#: (name, planner options, (forward passes, rows per pass)) at 10 000 model rows per step.
CASES = (
    ("random_shooting", {"num_sequences": 1000, "horizon": 10}, (10, 1000)),
    ("cem", {"population": 250, "iterations": 4, "horizon": 10}, (40, 250)),
    ("mppi", {"num_sequences": 1000, "horizon": 10}, (10, 1000)),
)


def measure(threads: int, repeats: int) -> list[dict[str, float | str | int]]:
    """Median milliseconds per planner step and per baseline, with ``threads`` threads."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = ForwardModel(ForwardModelConfig(SPOTMICRO_STATE_DIM, ACTION_DIM)).eval()
    network = torch.nn.Sequential(
        *[module for layer in model.layers for module in (layer, torch.nn.ReLU())][:-1]
    )
    sampler = ConstrainedActionSampler(LOWER, UPPER)
    reward = WalkingReward(REWARD_INDICES)
    state = torch.zeros(SPOTMICRO_STATE_DIM)
    state[reward.indices.height] = reward.height_target
    history = sampler.hold_history((LOWER + UPPER) / 2)

    calls: dict[str, Callable[[], object]] = {}
    for name, options, (passes, rows) in CASES:
        planner = make_planner(name, model=model, reward=reward, sampler=sampler, **options)
        calls[name] = lambda planner=planner: planner.plan(state, history, 0.5)
        inputs = torch.randn(rows, SPOTMICRO_STATE_DIM + ACTION_DIM)

        def bare(inputs: torch.Tensor = inputs, passes: int = passes) -> None:
            with torch.inference_mode():
                for _ in range(passes):
                    network(inputs)

        calls[f"{name} baseline"] = bare
    wall: dict[str, list[float]] = {key: [] for key in calls}
    cpu: dict[str, list[float]] = {key: [] for key in calls}
    for _ in range(3):  # warm up
        for call in calls.values():
            call()
    for _ in range(repeats):
        for key, call in calls.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            call()
            wall[key].append(time.perf_counter() - start)
            cpu[key].append(time.process_time() - start_cpu)
    results = []
    for name, _options, (passes, rows) in CASES:
        step = statistics.median(wall[name]) * 1e3
        baseline = statistics.median(wall[f"{name} baseline"]) * 1e3
        step_cpu = statistics.median(cpu[name]) * 1e3
        baseline_cpu = statistics.median(cpu[f"{name} baseline"]) * 1e3
        results.append(
            {
                "planner": name,
                "threads": threads,
                "model_rows": passes * rows,
                "step_ms": step,
                "baseline_ms": baseline,
                "overhead_percent": 100.0 * (step / baseline - 1.0),
                "step_cpu_ms": step_cpu,
                "baseline_cpu_ms": baseline_cpu,
                "cpu_overhead_percent": 100.0 * (step_cpu / baseline_cpu - 1.0),
            }
        )
    return results


def main() -> None:
    parser = ProgramParser(
        prog="python benchmarks/planner_speed.py", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--threads", type=thread_count, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=40)
    arguments = parser.parse_args()
    print(
        f"{'planner':16s} {'threads':>7s} {'rows':>6s} {'step ms':>8s} {'bare ms':>8s} "
        f"{'overhead':>8s} {'step cpu':>9s} {'bare cpu':>9s} {'overhead':>8s}"
    )
    for threads in arguments.threads:
        for row in measure(threads, arguments.repeats):
            print(
                f"{row['planner']:16s} {row['threads']:7d} {row['model_rows']:6d} "
                f"{row['step_ms']:8.2f} {row['baseline_ms']:8.2f} "
                f"{row['overhead_percent']:7.0f}% {row['step_cpu_ms']:9.2f} "
                f"{row['baseline_cpu_ms']:9.2f} {row['cpu_overhead_percent']:7.0f}%"
            )


if __name__ == "__main__":
    main()
