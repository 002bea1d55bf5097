"""Scenarios: dataclasses loaded from YAML with Drake's `yaml_load_typed`.

One YAML file (`scenarios.yaml` beside this module) holds many named scenarios; a
scenario can be overridden a second time by YAML text, as in Drake's `hardware_sim`.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real types.
import copy
import dataclasses
import math
from importlib import resources
from pathlib import Path
from typing import Optional

from pydrake.common.yaml import yaml_load_file, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from drake_metaloco import robot
from drake_metaloco.blocks.plant import default_plant_config


class ScenarioError(ValueError):
    """A scenario that cannot be loaded or cannot be simulated; the message says why."""


@dataclasses.dataclass
class FrictionConfig:
    """Piecewise-linear friction coefficient μ(t); a repeated time is a step."""

    times_s: list[float] = dataclasses.field(default_factory=lambda: [0.0])
    values: list[float] = dataclasses.field(default_factory=lambda: [0.8])


@dataclasses.dataclass
class PushConfig:
    """A force (N, world frame) on the base during [start_s, start_s + duration_s)."""

    start_s: float = 0.0
    duration_s: float = 0.2
    force_N: list[float] = dataclasses.field(default_factory=lambda: [0.0, 10.0, 0.0])


@dataclasses.dataclass
class MotorFaultConfig:
    """A joint blocked at `angle_rad` (None: where it is) during [start_s, end_s)."""

    joint: str = "front_right_hip_pitch"
    angle_rad: Optional[float] = None  # noqa: UP045 (yaml_load_typed)
    start_s: float = 0.0
    end_s: float = math.inf


@dataclasses.dataclass
class AmputationConfig:
    """A leg's lower part gone from `start_s` on, or from a time drawn by seed.

    With `random_start_s: [low, high]` the loss time is drawn uniformly in that interval
    (on the 50 Hz grid) for each seed, and `start_s` is ignored: training episodes that
    lose the leg at a different moment of the gait each time.
    """

    leg: str = "front_right"
    start_s: float = 0.0
    random_start_s: list[float] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class VelocityCommandConfig:
    """The commanded forward velocity: piecewise linear, or random when the interval > 0."""

    times_s: list[float] = dataclasses.field(default_factory=lambda: [0.0])
    values: list[float] = dataclasses.field(default_factory=lambda: [0.5])
    random_interval_s: float = 0.0
    random_low: float = -0.2
    random_high: float = 0.5


@dataclasses.dataclass
class Scenario:
    """Everything that defines an episode except the seed.

    `controller` is the one `simulate` uses when none is given (empty: the package
    default, `expert:default`), e.g. an expert trained for this scenario.
    """

    description: str = ""
    controller: str = ""
    duration_s: float = 10.0
    plant_config: MultibodyPlantConfig = dataclasses.field(default_factory=default_plant_config)
    friction: FrictionConfig = dataclasses.field(default_factory=FrictionConfig)
    pushes: list[PushConfig] = dataclasses.field(default_factory=list)
    motor_faults: list[MotorFaultConfig] = dataclasses.field(default_factory=list)
    amputations: list[AmputationConfig] = dataclasses.field(default_factory=list)
    command: VelocityCommandConfig = dataclasses.field(default_factory=VelocityCommandConfig)


def default_scenarios_file() -> Path:
    return Path(str(resources.files("drake_metaloco").joinpath("scenarios.yaml")))


def scenario_names(filename: Path | None = None) -> list[str]:
    """The names of the scenarios in a file, in file order."""
    path = filename or default_scenarios_file()
    data = _read_yaml(path)
    return list(data.keys())


def scenario_descriptions(filename: Path | None = None) -> dict[str, str]:
    path = filename or default_scenarios_file()
    return {name: str(entry.get("description", "")) for name, entry in _read_yaml(path).items()}


def _read_yaml(path: Path) -> dict:
    if not Path(path).is_file():
        raise ScenarioError(f"scenario file {path} does not exist")
    try:
        data = yaml_load_file(str(path))
    except Exception as error:  # Drake raises RuntimeError; yaml-cpp errors vary.
        raise ScenarioError(f"malformed YAML in {path}: {_one_line(error)}") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ScenarioError(f"{path} must map scenario names to scenarios")
    return data


def load_scenario(
    name: str = "default",
    *,
    filename: Path | None = None,
    text: str | None = None,
) -> Scenario:
    """Loads the scenario `name` from `filename` (the shipped file by default).

    `text`, YAML for a Scenario, then overrides its fields. Raises ScenarioError with
    the valid choices for an unknown name, malformed YAML or impossible values.
    """
    if text is not None and not text.strip():
        raise ScenarioError("--scenario-text is empty; give YAML, e.g. '{duration_s: 2.0}'")
    path = Path(filename) if filename is not None else default_scenarios_file()
    names = scenario_names(path)
    if name not in names:
        raise ScenarioError(f"unknown scenario {name!r}; valid scenarios: {', '.join(names)}")
    try:
        scenario = yaml_load_typed(
            schema=Scenario, filename=str(path), child_name=name, defaults=Scenario()
        )
        if text is not None:
            scenario = yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
    except Exception as error:
        source = "--scenario-text" if text else str(path)
        raise ScenarioError(f"invalid scenario {name!r} in {source}: {_one_line(error)}") from None
    validate_scenario(scenario)
    return scenario


def mirror_scenario(scenario: Scenario) -> Scenario:
    """The scenario mirrored across the robot's sagittal plane (y -> -y): lateral forces
    reversed, faults and amputations moved to the other side, a blocked hip-roll angle
    negated. Friction and the forward command are their own mirror images."""
    mirrored = copy.deepcopy(scenario)
    for push in mirrored.pushes:
        push.force_N = [push.force_N[0], -push.force_N[1], push.force_N[2]]
    for fault in mirrored.motor_faults:
        fault.joint = robot.mirrored_name(fault.joint)
        if fault.angle_rad is not None and robot.joint_type(fault.joint) == "hip_roll":
            fault.angle_rad = -fault.angle_rad
    for amputation in mirrored.amputations:
        amputation.leg = robot.mirrored_name(amputation.leg)
    if scenario.description:
        mirrored.description = f"Mirror image of: {scenario.description}"
    return mirrored


def is_own_mirror_image(scenario: Scenario) -> bool:
    """Whether mirroring changes nothing but the description (e.g. flat ground)."""
    mirrored = mirror_scenario(scenario)
    # Only these fields change in a mirror image (MultibodyPlantConfig has no __eq__).
    changed = ("pushes", "motor_faults", "amputations")
    return all(getattr(mirrored, name) == getattr(scenario, name) for name in changed)


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


# Ranges of what a scenario may ask for. A push of more than 100 N (4.4 times the robot's
# 22.8 N weight; the paper's pushes are 10 N) or a step beyond 10 ms is not an experiment
# with this robot but a way to make the physics diverge.
MAX_DURATION_S = 3600.0
MAX_TIME_STEP_S = 0.01
MAX_FRICTION = 10.0
MAX_PUSH_FORCE_N = 100.0
MAX_COMMAND_MPS = 2.0
MAX_SEED = 2**31 - 1  # seeds are kept exactly in a float parameter and a torch seed


def check_seed(seed: int) -> int:
    """Raises ScenarioError unless 0 <= seed <= MAX_SEED."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ScenarioError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    return seed


def _check_number(
    value: float, name: str, low: float, high: float, *, infinite_high: bool = False
) -> None:
    """Raises ScenarioError unless low <= value <= high (value may be +inf if allowed)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{name} must be a number, got {value!r}")
    if math.isinf(value) and value > 0 and infinite_high:
        return
    if not math.isfinite(value) or not low <= value <= high:
        upper = "inf" if infinite_high else f"{high:g}"
        raise ScenarioError(f"{name} must be finite and in [{low:g}, {upper}], got {value}")


def validate_scenario(scenario: Scenario) -> None:
    """Raises ScenarioError naming the first impossible value and its valid range."""
    if not scenario.duration_s > 0:
        raise ScenarioError(f"duration_s must be positive, got {scenario.duration_s}")
    _check_number(scenario.duration_s, "duration_s", 0.0, MAX_DURATION_S)
    if not scenario.plant_config.time_step > 0:
        raise ScenarioError("plant_config.time_step must be positive (the plant is discrete)")
    _check_number(scenario.plant_config.time_step, "plant_config.time_step", 0.0, MAX_TIME_STEP_S)
    friction = scenario.friction
    _check_schedule(friction.times_s, friction.values, "friction")
    for value in friction.values:
        if value < 0:
            raise ScenarioError(f"friction must be non-negative, got {friction.values}")
        _check_number(value, "friction values", 0.0, MAX_FRICTION)
    for push in scenario.pushes:
        if len(push.force_N) != 3:
            raise ScenarioError(f"push force_N must have 3 components, got {push.force_N}")
        if push.duration_s <= 0:
            raise ScenarioError(f"push duration_s must be positive, got {push.duration_s}")
        _check_number(push.start_s, "push start_s", 0.0, MAX_DURATION_S)
        _check_number(push.duration_s, "push duration_s", 0.0, MAX_DURATION_S, infinite_high=True)
        for component in push.force_N:
            _check_number(component, "push force_N", -MAX_PUSH_FORCE_N, MAX_PUSH_FORCE_N)
        if math.hypot(*push.force_N) > MAX_PUSH_FORCE_N:
            raise ScenarioError(
                f"push force_N {push.force_N} is over {MAX_PUSH_FORCE_N:g} N in magnitude"
            )
    for fault in scenario.motor_faults:
        if fault.joint not in robot.JOINT_NAMES:
            raise ScenarioError(
                f"unknown joint {fault.joint!r}; valid joints: {', '.join(robot.JOINT_NAMES)}"
            )
        kind = robot.joint_type(fault.joint)
        lower, upper = robot.POSITION_LOWER_LIMITS[kind], robot.POSITION_UPPER_LIMITS[kind]
        if fault.angle_rad is not None:
            _check_number(fault.angle_rad, f"blocked angle of {fault.joint}", lower, upper)
        _check_number(fault.start_s, f"motor fault of {fault.joint}: start_s", 0.0, MAX_DURATION_S)
        if not fault.end_s > fault.start_s:
            raise ScenarioError(f"motor fault of {fault.joint}: end_s must be after start_s")
    for amputation in scenario.amputations:
        if amputation.leg not in robot.LEG_NAMES:
            raise ScenarioError(
                f"unknown leg {amputation.leg!r}; valid legs: {', '.join(robot.LEG_NAMES)}"
            )
        _check_number(amputation.start_s, "amputation start_s", 0.0, MAX_DURATION_S)
        if amputation.random_start_s:
            interval = amputation.random_start_s
            if len(interval) != 2:
                raise ScenarioError(
                    f"amputation random_start_s: need [low, high], got {len(interval)} values"
                )
            for value in interval:
                _check_number(value, "amputation random_start_s", 0.0, MAX_DURATION_S)
            if interval[0] > interval[1]:
                raise ScenarioError("amputation random_start_s: need low <= high")
    command = scenario.command
    _check_schedule(command.times_s, command.values, "command")
    for value in (*command.values, command.random_low, command.random_high):
        _check_number(value, "command velocity", -MAX_COMMAND_MPS, MAX_COMMAND_MPS)
    _check_number(command.random_interval_s, "command random_interval_s", 0.0, MAX_DURATION_S)
    if command.random_low > command.random_high:
        raise ScenarioError("command: need random_interval_s >= 0 and random_low <= random_high")


def _check_schedule(times_s: list[float], values: list[float], what: str) -> None:
    if not times_s or len(times_s) != len(values):
        raise ScenarioError(f"{what}: times_s and values must be non-empty and equally long")
    for time_s in times_s:
        _check_number(time_s, f"{what} times_s", 0.0, MAX_DURATION_S)
    if any(later < earlier for earlier, later in zip(times_s, times_s[1:], strict=False)):
        raise ScenarioError(f"{what}: times_s must be non-decreasing, got {times_s}")
