"""Real-time factor of a 10 s episode with the `random` controller, and its replay size.

    python benchmarks/simulation_speed.py [--episodes 3] [--time-step 0.004]

Plant + 250 Hz joint PD + observation + a 50 Hz controller, no learning. Prints the
median over episodes (the first, which includes start-up, is reported apart).
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

import torch

from drake_metaloco.blocks.controllers import make_controller
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.simulate import run
from drake_metaloco.scenario import load_scenario


def main() -> None:
    parser = ProgramParser(prog="python benchmarks/simulation_speed.py", description=__doc__)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--time-step", type=float, default=None, help="plant step (s)")
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    if args.episodes < 1 or not args.duration > 0:
        parser.error("--episodes must be at least 1 and --duration positive")
    torch.set_num_threads(1)
    text = f"plant_config: {{time_step: {args.time_step}}}" if args.time_step else None
    scenario = load_scenario("default", text=text)
    runner = EpisodeRunner(MakeScenarioDiagram(scenario, make_controller("random")))
    factors = []
    for seed in range(args.episodes + 1):
        log = runner.run(duration_s=args.duration, seed=seed, stop_on_fall=False)
        factors.append(log.duration_s / log.wall_time_s)
    print(
        f"plant time step: {scenario.plant_config.time_step * 1e3:.1f} ms (SAP), "
        f"joint PD 250 Hz, controller `random` 50 Hz, {args.duration:.0f} s episodes"
    )
    print(f"real-time factor, first episode:  {factors[0]:.1f}x")
    print(
        f"real-time factor, median of {args.episodes}:   {statistics.median(factors[1:]):.1f}x"
        f"  (min {min(factors[1:]):.1f}x, max {max(factors[1:]):.1f}x)"
    )

    with tempfile.TemporaryDirectory() as directory:
        replay = Path(directory) / "replay.html"
        metrics = run(
            scenario=scenario,
            scenario_name="default",
            controller="random",
            duration_s=args.duration,
            seed=0,
            replay_path=replay,
            stop_on_fall=False,
        )
        size_mb = replay.stat().st_size / 1e6
    print(
        f"with Meshcat recording: {metrics['realtime_factor']:.1f}x real time, "
        f"replay of {metrics['duration_s']:.1f} s: {size_mb:.2f} MB"
    )


if __name__ == "__main__":
    main()
