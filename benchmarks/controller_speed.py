"""Real-time factor and MPC step of the shipped controllers, on one torch thread, idle and
beside one busy process.

    python benchmarks/controller_speed.py [--seconds 2] [--repeats 3]
        [--out results/controller_speed] [--controllers any_leg expert:default ...]

Each controller walks `--seconds` of its own scenario (the scenario `simulate` runs it in
by default, else `default`) once idle and once beside one process spinning on a core (the
load the threading rule is about), `--repeats` times, the controllers interleaved so that
the machine's drift falls on all alike; `--out`/report.md gets the medians over the
repeats of the MPC step median and of the episode's real-time factor.
"""

from __future__ import annotations

import os
import statistics
import sys
from pathlib import Path

import torch

from drake_metaloco.blocks.controllers import ControllerError, make_controller
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner
from drake_metaloco.programs.artifacts import atomic_write_text
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import output_path, outputs_refused
from drake_metaloco.programs.simulate import scenario_controller
from drake_metaloco.scenario import DEFAULT_ROBOT, load_scenario, scenario_names
from drake_metaloco.studies.three_legs import ANY_LEG_CONTROLLER, ANY_LEG_REAL_TIME

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mpc_speed import busy_process  # noqa: E402  (benchmarks/ is not a package)
from peers import cpu_name  # noqa: E402

#: Measured besides every scenario's own controller: `any_leg`, also with the planner that
#: runs in real time, and the meta-models.
EXTRA_CONTROLLERS = (
    ANY_LEG_CONTROLLER,
    ANY_LEG_CONTROLLER + ANY_LEG_REAL_TIME,
    "meta:four_conditions",
    "meta:three_legs",
)

#: The report's folder: the one shipped folder this benchmark writes.
REPORT_FOLDER = "results/controller_speed"


def shipped_controllers() -> dict[str, str]:
    """Controller -> the scenario it is measured in: every SpotMicro scenario's own
    controller in its first scenario, and `EXTRA_CONTROLLERS` in `default`."""
    chosen: dict[str, str] = {}
    for name in scenario_names():
        scenario = load_scenario(name)
        if scenario.robot == DEFAULT_ROBOT:
            chosen.setdefault(scenario_controller(scenario), name)
    for controller in EXTRA_CONTROLLERS:
        chosen.setdefault(controller, "default")
    return chosen


def measure(controller: str, scenario: str, seconds: float) -> tuple[float | None, float]:
    """(MPC step median in ms, or None for a controller without one; real-time factor)."""
    log = EpisodeRunner(MakeScenarioDiagram(load_scenario(scenario), make_controller(controller)))
    episode = log.run(duration_s=seconds, seed=0, stop_on_fall=False)
    step = episode.extras.get("mpc_step_ms_median")
    return step, episode.duration_s / max(episode.wall_time_s, 1e-9)


def main(argv: list[str] | None = None) -> int:
    parser = ProgramParser(
        prog="python benchmarks/controller_speed.py", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="measurements per cell")
    parser.add_argument("--controllers", nargs="+", default=None, help="default: the shipped")
    parser.add_argument("--out", type=output_path, default=Path(f"{REPORT_FOLDER}"))
    args = parser.parse_args(argv)
    if outputs_refused(parser, args, {"--out": [REPORT_FOLDER]}):
        return 2
    if not args.seconds > 0:
        print(f"--seconds must be positive, got {args.seconds}", file=sys.stderr)
        return 2
    if args.repeats < 1:
        print(f"--repeats must be at least 1, got {args.repeats}", file=sys.stderr)
        return 2
    controllers = shipped_controllers()
    if args.controllers:
        controllers = {c: controllers.get(c, "default") for c in args.controllers}
    torch.set_num_threads(1)
    measured: dict[tuple[str, bool], list[tuple[float | None, float]]] = {}
    try:
        for _ in range(args.repeats):
            for controller, scenario in controllers.items():
                for busy in (False, True):
                    with busy_process(busy):
                        cell = measure(controller, scenario, args.seconds)
                    measured.setdefault((controller, busy), []).append(cell)
    except ControllerError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2

    def medians(cells: list[tuple[float | None, float]]) -> tuple[float | None, float]:
        steps = [step for step, _ in cells if step is not None]
        return (statistics.median(steps) if steps else None), statistics.median(
            factor for _, factor in cells
        )

    rows = [
        (controller, scenario, [medians(measured[(controller, busy)]) for busy in (False, True)])
        for controller, scenario in controllers.items()
    ]

    def step(value: float | None) -> str:
        return "—" if value is None else f"{value:.1f} ms"

    lines = [
        "# Real-time factor and MPC step of the shipped controllers",
        "",
        f"`python benchmarks/controller_speed.py --seconds {args.seconds:g} --repeats "
        f"{args.repeats}`: one torch thread; each controller walks {args.seconds:g} s of its "
        f"scenario, idle and beside one process spinning on a core, {args.repeats} times "
        f"(medians). CPU: {cpu_name()}, {os.cpu_count()} cores; load average "
        f"{os.getloadavg()[0]:.1f} at the end.",
        "",
        "| controller | scenario | MPC step, idle | real time, idle | MPC step, busy | "
        "real time, busy |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for controller, scenario, ((idle_step, idle_rtf), (busy_step, busy_rtf)) in rows:
        lines.append(
            f"| `{controller}` | {scenario} | {step(idle_step)} | {idle_rtf:.2f}× | "
            f"{step(busy_step)} | {busy_rtf:.2f}× |"
        )
    slow = [c for c, _, ((_, idle_rtf), _) in rows if idle_rtf < 1.0]
    lines.append(
        "\nSlower than real time idle: "
        + (", ".join(f"`{c}`" for c in slow) if slow else "none")
        + f". Median real-time factor idle: {statistics.median(r[2][0][1] for r in rows):.2f}×."
    )
    text = "\n".join(lines) + "\n"
    atomic_write_text(args.out / "report.md", text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
