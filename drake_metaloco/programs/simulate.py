"""Simulates a scenario headless and saves a Meshcat HTML replay.

    python -m drake_metaloco.simulate --scenario amputation
    python -m drake_metaloco.simulate --scenario amputation --robot NAME
    python -m drake_metaloco.simulate --list

The replay is a self-contained HTML page: open it in a browser, no server needed.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import logging
import sys
from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatParams
from tqdm import tqdm

from drake_metaloco.blocks.controllers import (
    DEFAULT_CONTROLLER,
    DEFAULT_TORCH_THREADS,
    ControllerError,
    controller_choices,
    make_controller,
    set_torch_threads,
)
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner, episode_metrics
from drake_metaloco.learning.control_rate import CONTROL_PERIOD_S
from drake_metaloco.programs.artifacts import (
    OutputError,
    atomic_write_text,
    check_output_file,
    interrupted,
    is_regular_or_new,
    json_text,
    safe_file_name,
    written_line,
    written_mark,
)
from drake_metaloco.programs.cli import ProgramParser
from drake_metaloco.programs.output_paths import check_output_paths, check_outputs, output_path
from drake_metaloco.robots import (
    DEFAULT_ROBOT,
    RobotDescriptionError,
    robot_description,
    robot_names,
)
from drake_metaloco.scenario import (
    Scenario,
    ScenarioError,
    check_duration,
    check_seed,
    load_scenario,
    scenario_descriptions,
)

DIVERGED_EXIT_CODE = 3  # the physics blew up; 2 is bad input
_meshcat: Meshcat | None = None


def shared_meshcat() -> Meshcat:
    """One Meshcat server per process, on a free port; it needs no display."""
    global _meshcat
    if _meshcat is None:
        # Its "listening at http://localhost:PORT" line points at a server that is gone
        # when the command ends (the replay is a file): not worth a line on stderr.
        drake_logger = logging.getLogger("drake")
        level = drake_logger.level
        drake_logger.setLevel(logging.WARNING)
        try:
            _meshcat = Meshcat(MeshcatParams(port=0))
        finally:
            drake_logger.setLevel(level)
    return _meshcat


#: The longest default replay name (a file name has at most 255 bytes on most systems).
MAX_REPLAY_NAME = 200


def default_replay_path(
    scenario_name: str,
    controller: str,
    *,
    seed: int = 0,
    duration_s: float | None = None,
    scenario_text: str | None = None,
    scenario_file: Path | None = None,
    robot: str = DEFAULT_ROBOT,
) -> Path:
    """outputs/SCENARIO_CONTROLLER.html (SCENARIO_ROBOT_CONTROLLER for another robot than
    the SpotMicro), with the seed, duration and a digest of any override in the name, so
    that a run with other options never replaces another's."""
    name = f"{scenario_name}_{controller}"
    if robot != DEFAULT_ROBOT:
        name = f"{scenario_name}_{robot}_{controller}"
    if seed:
        name += f"_seed{seed}"
    if duration_s is not None:
        name += f"_{duration_s:g}s"
    if scenario_text or scenario_file:
        digest = hashlib.sha1(f"{scenario_file}|{scenario_text}".encode()).hexdigest()[:8]
        name += f"_{digest}"
    name = safe_file_name(name)
    if len(name) > MAX_REPLAY_NAME:  # a long controller path or options: still one file
        digest = hashlib.sha1(name.encode()).hexdigest()[:8]
        name = f"{name[: MAX_REPLAY_NAME - 9]}_{digest}"
    return Path("outputs") / f"{name}.html"


def scenario_controller(scenario: Scenario) -> str:
    """The controller a scenario runs with by default: its own, else its robot's default
    (the SpotMicro's: the package's, `expert:default`)."""
    return scenario.controller or robot_description(scenario.robot).default_controller


def with_robot(scenario: Scenario, robot: str | None) -> Scenario:
    """`scenario` on `robot` (None: its own). A scenario's controller was chosen for its
    own robot: on another, the scenario runs with that robot's default controller."""
    if robot is None or robot == scenario.robot:
        return scenario
    if robot not in robot_names():
        raise ScenarioError(f"unknown robot {robot!r}; valid robots: {', '.join(robot_names())}")
    return dataclasses.replace(scenario, robot=robot, controller="")


def run(
    *,
    scenario: Scenario,
    scenario_name: str,
    controller: str = DEFAULT_CONTROLLER,
    duration_s: float | None = None,
    seed: int = 0,
    replay_path: Path | None = None,
    stop_on_fall: bool = True,
    condition_series_path: Path | None = None,
    progress: bool = False,
) -> dict:
    """Runs one episode and returns its metrics; writes the replay if `replay_path`.

    The episode ends at a fall (|roll| or |pitch| > π/4) unless `stop_on_fall` is False.
    With a `meta:` controller the condition likelihoods at every step are written to
    `condition_series_path` (CSV), whose path the metrics then give. `progress` shows
    the simulated seconds on stderr as they go (the command does on a terminal).
    """
    if duration_s is not None:
        check_duration(duration_s, "--duration")
    controller_system = make_controller(controller, robot=robot_description(scenario.robot))
    meshcat = shared_meshcat() if replay_path is not None else None
    if meshcat is not None:
        meshcat.Delete()
    systems = MakeScenarioDiagram(
        scenario, controller_system, meshcat=meshcat, name=f"{scenario_name}_{controller}"
    )
    runner = EpisodeRunner(systems)
    duration = duration_s if duration_s is not None else scenario.duration_s
    with tqdm(
        total=round(duration / CONTROL_PERIOD_S),
        disable=not progress,
        desc=f"{scenario_name} with {controller}",
        unit="step",
        leave=False,
        file=sys.stderr,
    ) as bar:
        log = runner.run(
            duration_s=duration,
            seed=seed,
            stop_on_fall=stop_on_fall,
            record=replay_path is not None,
            step_callback=lambda step, context: bar.update(1) if step else None,
        )
    metrics = {"scenario": scenario_name, "controller": controller, "seed": seed}
    metrics |= {"diverged": False} | episode_metrics(log)
    if "condition_likelihoods" in log.extras:
        metrics["condition_names"] = log.extras["condition_names"]
        metrics["most_likely_condition_share"] = log.extras["most_likely_condition_share"]
        if condition_series_path is not None:
            _write_condition_series(Path(condition_series_path), log.extras)
            metrics["condition_estimates_csv"] = str(condition_series_path)
    if replay_path is not None:
        atomic_write_text(Path(replay_path), meshcat.StaticHtml())
        metrics["replay"] = str(replay_path)
    return metrics


def _write_condition_series(path: Path, extras: dict) -> None:
    names = extras["condition_names"]
    lines = ["time_s," + ",".join(f"likelihood_{name}" for name in names) + ",most_likely"]
    for time_s, likelihoods in zip(
        extras["condition_times_s"], extras["condition_likelihoods"], strict=True
    ):
        values = ",".join(f"{value:.6g}" for value in likelihoods)
        lines.append(f"{time_s:.3f},{values},{names[int(likelihoods.argmax())]}")
    atomic_write_text(path, "\n".join(lines) + "\n")


def _overrides(args: argparse.Namespace, scenario: Scenario, own_robot: str) -> list[str]:
    """What the command line set over the named scenario, as the summary says it."""
    overrides = []
    if args.scenario_file is not None:
        overrides.append(f"scenario file {args.scenario_file}")
    if args.scenario_text:
        overrides.append(f"scenario text {args.scenario_text}")
    if scenario.robot != own_robot:
        overrides.append(f"robot {scenario.robot} (the scenario's: {own_robot})")
    if args.controller:
        name, _, options = args.controller.partition("?")
        own = scenario_controller(scenario)
        if name != own.partition("?")[0]:
            overrides.append(f"controller {name} (the scenario's: {own})")
        if options:
            overrides.append("controller options " + ", ".join(options.split("&")))
    if args.duration is not None:
        overrides.append(
            f"duration {args.duration:g} s (the scenario's: {scenario.duration_s:g} s)"
        )
    return overrides


def _summary(metrics: dict, overrides: list[str] | None = None) -> str:
    fell = f"fell at {metrics['fell_at_s']:.2f} s" if metrics["fell"] else "did not fall"
    lines = [
        f"{metrics['scenario']} with {metrics['controller']} (seed {metrics['seed']}): "
        f"{metrics['duration_s']:.2f} s simulated, {fell}",
        *([f"  overrides: {'; '.join(overrides)}"] if overrides else []),
        f"  distance {metrics['distance_m']:+.3f} m, lateral drift "
        f"{metrics['lateral_drift_m']:+.3f} m, mean forward velocity "
        f"{metrics['mean_forward_velocity_mps']:+.3f} m/s",
        f"  max |roll| {metrics['max_abs_roll_rad']:.3f} rad, max |pitch| "
        f"{metrics['max_abs_pitch_rad']:.3f} rad, desired-joint jerk RMS "
        f"{metrics['desired_joint_jerk_rms']:.3g} rad/s³",
        f"  wall time {metrics['wall_time_s']:.2f} s ({metrics['realtime_factor']:.2g}× real time)",
    ]
    if "velocity_rmse_mps" in metrics:
        lines.append(
            f"  forward-velocity RMSE to the command {metrics['velocity_rmse_mps']:.3f} m/s"
        )
    if metrics.get("mpc_step_ms_median") is not None:
        lines.append(f"  MPC step median {metrics['mpc_step_ms_median']:.1f} ms")
    lines += _recognised(metrics)
    if "replay" in metrics:
        lines.append(f"  replay: {metrics['replay']}")
    return "\n".join(lines)


def _recognised(metrics: dict) -> list[str]:
    """What the controller recognised during the episode, as the summary says it: the leg
    its detector found lost (any_leg), the first motor found blocked (adaptive), the
    conditions its adapter found likely (meta)."""
    lines = []
    if "lost_leg_detected" in metrics:
        leg, at_s = metrics["lost_leg_detected"], metrics.get("lost_leg_detected_at_s")
        found = f"{leg} at {at_s:.2f} s" if leg is not None and at_s is not None else leg
        lines.append(f"  leg loss recognised: {found or 'none'}")
    if "blocked_joint_detected" in metrics:
        joint, at_s = metrics["blocked_joint_detected"], metrics.get("blocked_joint_detected_at_s")
        found = f"{joint} at {at_s:.2f} s" if joint is not None and at_s is not None else joint
        count = metrics.get("blocked_joints_detected") or 0
        more = f" (and {count - 1} more)" if count > 1 else ""
        lines.append(f"  blocked motor recognised: {found or 'none'}{more}")
    shares = metrics.get("most_likely_condition_share")
    if isinstance(shares, dict) and shares:
        ranked = sorted(shares.items(), key=lambda item: -item[1])
        shown = ", ".join(f"{name} {share:.0%}" for name, share in ranked)
        lines.append(f"  most likely condition (share of the steps): {shown}")
    return lines


def _parser() -> argparse.ArgumentParser:
    parser = ProgramParser(
        module=__name__, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", default="default", help="scenario name (see --list)")
    parser.add_argument("--scenario-file", type=Path, help="YAML file of named scenarios")
    parser.add_argument("--scenario-text", help="YAML that overrides the scenario's fields")
    parser.add_argument(
        "--robot",
        help=f"{', '.join(robot_names())} (default: the scenario's, {DEFAULT_ROBOT}); on "
        "another robot than the scenario's, its default controller is the robot's",
    )
    parser.add_argument(
        "--controller",
        help=f"{controller_choices()} (default: the scenario's controller, else the "
        f"robot's: {DEFAULT_CONTROLLER} on the {DEFAULT_ROBOT})",
    )
    parser.add_argument("--duration", type=float, help="seconds (default: the scenario's)")
    parser.add_argument(
        "--seed", type=int, default=0, help="the episode's seed: random draws, pushes, losses"
    )
    parser.add_argument("--output", type=output_path, help="replay HTML path (default outputs/…)")
    parser.add_argument("--no-replay", action="store_true", help="do not record a replay")
    parser.add_argument("--metrics-json", type=output_path, help="write the metrics here")
    parser.add_argument(
        "--continue-after-fall",
        action="store_true",
        help="simulate the whole duration even after a fall (default: end at the fall)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=DEFAULT_TORCH_THREADS,
        help=f"torch threads of the controller (default {DEFAULT_TORCH_THREADS}: robust when "
        "anything else runs on the machine)",
    )
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    mark = written_mark()
    try:
        check_outputs(
            parser, args, extra=[(CONDITIONS_CSV, _condition_series_path(args.metrics_json))]
        )
        if args.list:
            for name, description in scenario_descriptions(args.scenario_file).items():
                print(f"{name:22s} {description}")
            return 0
        set_torch_threads(args.threads)
        check_seed(args.seed)
        if args.duration is not None:
            check_duration(args.duration, "--duration")
        scenario = load_scenario(
            args.scenario, filename=args.scenario_file, text=args.scenario_text
        )
        own_robot = scenario.robot
        scenario = with_robot(scenario, args.robot)
        controller = args.controller or scenario_controller(scenario)
        replay = None
        if not args.no_replay:
            replay = args.output or default_replay_path(
                args.scenario,
                controller,
                seed=args.seed,
                duration_s=args.duration,
                scenario_text=args.scenario_text,
                scenario_file=args.scenario_file,
                robot=scenario.robot,
            )
        # Checked before the work, so a long run never ends in an unwritable path.
        outputs = {"--output": replay, "--metrics-json": args.metrics_json}
        check_output_paths({**outputs, CONDITIONS_CSV: _condition_series_path(args.metrics_json)})
        for flag, path in outputs.items():
            if path is not None:
                check_output_file(Path(path), flag)
        metrics = run(
            scenario=scenario,
            scenario_name=args.scenario,
            controller=controller,
            duration_s=args.duration,
            seed=args.seed,
            replay_path=replay,
            stop_on_fall=not args.continue_after_fall,
            condition_series_path=_condition_series_path(args.metrics_json),
            progress=sys.stderr.isatty(),
        )
        print(_summary(metrics, _overrides(args, scenario, own_robot)))
        if args.metrics_json is not None:
            atomic_write_text(args.metrics_json, json_text(metrics))
    except (ScenarioError, ControllerError, OutputError, RobotDescriptionError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return interrupted(written_line(mark, "no replay or metrics written"))
    if metrics["diverged"]:
        print(
            f"error: the simulation diverged at {metrics['diverged_at_s']:.2f} s; the metrics "
            "stop at the last sound state",
            file=sys.stderr,
        )
        return DIVERGED_EXIT_CODE
    return 0


#: The CSV written beside --metrics-json, as an output's name in a refusal.
CONDITIONS_CSV = "--metrics-json's conditions CSV"


def _condition_series_path(metrics_json: Path | None) -> Path | None:
    """The CSV beside the metrics file; none beside a device or FIFO (e.g. /dev/stdout)."""
    if metrics_json is None or not is_regular_or_new(metrics_json):
        return None
    return metrics_json.with_suffix(".conditions.csv")


if __name__ == "__main__":
    sys.exit(main())
