"""Steps per second of the Gymnasium environment (`drake_metaloco/SpotMicro-v0`) on one
core: what a model-free learner's budget costs in simulation alone.

    python benchmarks/gym_speed.py [--scenario default] [--steps 2000] [--repeats 3]
        [--out results/gym_speed]

Uniform random actions in [-1, 1] (the normalised action box), one torch thread; an
episode that ends (a fall, or the scenario's duration) is reset and counted on. Prints
and writes `--out`/report.md: the median over `--repeats` runs of `--steps` steps (the
first reset, which builds the diagram, is not counted), the CPU and the load average
beside it, since a second busy process changes the figure.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from drake_metaloco.programs.artifacts import atomic_write_text
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import output_path, outputs_refused
from drake_metaloco.scenario import scenario_names

sys.path.insert(0, str(Path(__file__).resolve().parent))
from peers import cpu_name  # noqa: E402  (benchmarks/ is not a package)

#: The report's folder: the one shipped folder this benchmark writes.
REPORT_FOLDER = "results/gym_speed"


def steps_per_second(scenario: str, steps: int, repeats: int, seed: int = 0) -> list[float]:
    """`repeats` measurements of the environment's steps per second over `steps` steps."""
    import gymnasium

    import drake_metaloco.gym  # noqa: F401 (registers the environment)

    env = gymnasium.make("drake_metaloco/SpotMicro-v0", scenario=scenario)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - start))
    env.close()
    return rates


def main(argv: list[str] | None = None) -> int:
    parser = ProgramParser(
        prog="python benchmarks/gym_speed.py", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--scenario", default="default", help="the scenario to step")
    parser.add_argument("--steps", type=int, default=2000, help="steps per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="measurements")
    parser.add_argument("--out", type=output_path, default=Path(REPORT_FOLDER), help="report")
    args = parser.parse_args(argv)
    if outputs_refused(parser, args, {"--out": [REPORT_FOLDER]}):
        return 2
    if args.scenario not in scenario_names():
        print(
            f"error: unknown scenario {args.scenario!r}; valid: {', '.join(scenario_names())}",
            file=sys.stderr,
        )
        return 2
    if args.steps < 1 or args.repeats < 1:
        print("--steps and --repeats must be at least 1", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    rates = steps_per_second(args.scenario, args.steps, args.repeats)
    load = os.getloadavg()[0]
    lines = [
        f"# Steps per second of `drake_metaloco/SpotMicro-v0` (scenario `{args.scenario}`)",
        "",
        f"`python benchmarks/gym_speed.py --scenario {args.scenario} --steps {args.steps} "
        f"--repeats {args.repeats}`: random actions, one torch thread, one process.",
        "",
        f"- **{statistics.median(rates):.0f} steps/s** median of {args.repeats} runs of "
        f"{args.steps} steps (min {min(rates):.0f}, max {max(rates):.0f}); "
        f"{statistics.median(rates) / 50:.1f}x real time at 50 steps per simulated second",
        f"- CPU: {cpu_name()}, {os.cpu_count()} cores; load average {load:.1f} while it ran "
        "(other busy processes slow it)",
    ]
    text = "\n".join(lines) + "\n"
    atomic_write_text(args.out / "report.md", text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
