"""MPC step time in the diagram vs bare batched forward passes, and training wall time.

    python benchmarks/mpc_speed.py [--expert default] [--threads 2] [--repeats 3]

For the shipped planner and for random shooting at (N_pop, H) = (1000, 10), (2000, 15),
(10 000, 25): the MPC LeafSystem's median step time in a default-scenario episode, next
to the median time of the same H batched forward passes of N rows through the bare MLP,
and their ratio (planner overhead = ratio − 1). Then the shipped expert's training wall
time per episode, from its training log.

This machine's speed drifts from minute to minute, so each configuration is measured
`--repeats` times, the MPC episode and the bare passes one right after the other; the
table gives the medians over the repeats and the range of the ratio.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import time

import torch

from drake_metaloco import robot
from drake_metaloco.blocks.controllers.mpc import MpcController, load_expert, resolve_expert
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.learning.planning.mpc_config import MpcConfig
from drake_metaloco.scenario import load_scenario


def bare_forward_ms(model, rows: int, horizon: int, repeats: int = 15) -> float:
    """Median time of `horizon` chained forward passes of `rows` rows."""
    states = torch.randn(rows, 34)
    actions = torch.as_tensor(robot.nominal_joint_positions(), dtype=torch.float32).expand(rows, 12)
    times = []
    with torch.inference_mode():
        for _ in range(repeats):
            start = time.perf_counter()
            current = states
            for _ in range(horizon):
                current = model(current, actions)
            times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def mpc_step_ms(model, config: MpcConfig, steps: int) -> float:
    controller = MpcController(model, config)
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), controller))
    log = runner.run(duration_s=steps * 0.02, seed=0, stop_on_fall=False)
    return log.extras["mpc_step_ms_median"]


def meta_adapter_row(meta: str, steps: int = 60, planner_options: dict | None = None) -> None:
    """The meta-adapter's step time and adapter + MPC together, per 50 Hz step; with
    `planner_options`, the shipped planner with these options changed."""
    from drake_metaloco.blocks.controllers import make_controller
    from drake_metaloco.blocks.controllers.meta_adapter import MetaController

    try:
        controller = make_controller(f"meta:{meta}")
    except ValueError:
        print(f"no meta-trained model {meta!r}: skipping the adapter row")
        return
    if planner_options:
        config = controller.mpc.config
        options = dict(config.planner_options) | planner_options
        controller = MetaController(
            controller.adapter.meta_model,
            MpcConfig(**(config.to_dict() | {"planner_options": options})),
            controller.adapter.config,
        )
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("sequence"), controller))
    runner.run(duration_s=steps * 0.02, seed=0, stop_on_fall=False)
    root = runner.simulator.get_context()
    adapter_log = controller.adapter.Diagnostics(controller.adapter.GetMyContextFromRoot(root))
    mpc_times = controller.mpc.step_times_ms(controller.mpc.GetMyContextFromRoot(root))
    adapter_times = [
        entry[2]
        for entry in controller.adapter.step_log(controller.adapter.GetMyContextFromRoot(root))
    ]
    together = [a + m for a, m in zip(adapter_times, mpc_times, strict=True)]
    print(
        f"meta-adapter ({meta}, {controller.mpc.config.planner} "
        f"{controller.mpc.config.planner_options}, K = {controller.adapter.window}, "
        f"{controller.adapter.inner_steps} inner steps): adapter median "
        f"{adapter_log['adapter_step_ms_median']:.1f} ms, MPC median "
        f"{statistics.median(mpc_times):.1f} ms, adapter + MPC median "
        f"{statistics.median(together):.1f} ms per 50 Hz step"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--expert", default="default")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3, help="measurements per row")
    parser.add_argument("--meta", default="four_conditions", help="meta-trained model")
    parser.add_argument(
        "--meta-planner",
        type=json.loads,
        help="also time the meta controller with these planner options, as JSON, e.g. "
        "'{\"iterations\": 3}'",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    directory = resolve_expert(args.expert)
    model, shipped = load_expert(directory)
    rows_budget = shipped.planner_options
    print(f"expert {directory}, torch {torch.__version__}, {args.threads} thread(s)")
    configurations = [(f"shipped: {shipped.planner} {rows_budget}", shipped, 60)]
    for population, horizon, steps in [(1000, 10, 60), (2000, 15, 30), (10_000, 25, 8)]:
        config = MpcConfig(
            **(
                shipped.to_dict()
                | {
                    "planner": "random_shooting",
                    "planner_options": {"num_sequences": population, "horizon": horizon},
                }
            )
        )
        configurations.append((f"random shooting {population} x {horizon}", config, steps))
    print(
        f"{'configuration':58s} {'rows/step':>10s} {'MPC step':>10s} {'bare MLP':>10s} "
        f"{'ratio':>6s}  ratio range"
    )
    for label, config, steps in configurations:
        controller = MpcController(model, config)
        evaluations = controller.model_evaluations_per_step
        if config.planner == "cem":
            rows = config.planner_options["population"]
            passes = config.planner_options["horizon"] * config.planner_options["iterations"]
        else:
            rows = config.planner_options["num_sequences"]
            passes = config.planner_options["horizon"]
        steps_ms, bare_ms = [], []
        for _ in range(max(1, args.repeats)):
            steps_ms.append(mpc_step_ms(model, config, steps))
            bare_ms.append(bare_forward_ms(model, rows, passes))
        ratios = [step / bare for step, bare in zip(steps_ms, bare_ms, strict=True)]
        print(
            f"{label:58s} {evaluations:10d} {statistics.median(steps_ms):8.1f}ms "
            f"{statistics.median(bare_ms):8.1f}ms {statistics.median(ratios):6.2f}  "
            f"{min(ratios):.2f}–{max(ratios):.2f}"
        )

    meta_adapter_row(args.meta)
    if args.meta_planner:
        meta_adapter_row(args.meta, planner_options=args.meta_planner)

    log_path = directory / "training_log.csv"
    if log_path.is_file():
        with log_path.open() as file:
            rows = list(csv.DictReader(file))
        mpc = [r for r in rows if r["controller"] == "mpc"]
        per_episode = [float(r["episode_wall_time_s"]) for r in mpc]
        total = float(rows[-1]["total_wall_time_s"])
        print(
            f"training: {len(rows)} episodes ({len(mpc)} MPC), {total / 60:.1f} min in all; "
            f"MPC episode median {statistics.median(per_episode):.1f} s, "
            f"last 10 mean {statistics.mean(per_episode[-10:]):.1f} s"
        )


if __name__ == "__main__":
    main()
