"""Scenarios: dataclasses loaded from YAML with Drake's `yaml_load_typed`.

One YAML file (`scenarios.yaml` beside this module) holds many named scenarios; a
scenario can be overridden a second time by YAML text, as in Drake's `hardware_sim`.
"""

# No `from __future__ import annotations`: yaml_load_typed needs real types.
import copy
import dataclasses
from importlib import resources
from pathlib import Path

from pydrake.common.yaml import yaml_load_file, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from drake_metaloco.blocks.command import VelocityCommandConfig
from drake_metaloco.blocks.perturbations.amputation import AmputationConfig
from drake_metaloco.blocks.perturbations.friction import FrictionConfig
from drake_metaloco.blocks.perturbations.motor_fault import MotorFaultConfig
from drake_metaloco.blocks.perturbations.push import PushConfig
from drake_metaloco.blocks.plant import check_plant_config, default_plant_config
from drake_metaloco.blocks.schedule import MAX_TIME_S, ConfigError, check_number
from drake_metaloco.learning.yaml_limits import YamlLimitError, check_yaml_limits, read_limited_text
from drake_metaloco.robots import DEFAULT_ROBOT, mirrored_name, robot_description, robot_names

__all__ = [  # the block configs a scenario is made of, importable from here too
    "AmputationConfig",
    "FrictionConfig",
    "MotorFaultConfig",
    "PushConfig",
    "Scenario",
    "ScenarioError",
    "VelocityCommandConfig",
    "load_scenario",
]


class ScenarioError(ValueError):
    """A scenario that cannot be loaded or cannot be simulated; the message says why."""


@dataclasses.dataclass
class Scenario:
    """Everything that defines an episode except the seed.

    `robot` is the robot's name (`drake_metaloco.robots`; `simulate --robot` overrides
    it). `controller` is the one `simulate` uses when none is given (empty: the robot's
    default, the SpotMicro's `expert:default`), e.g. an expert trained for this scenario.
    Joint and leg names (blocked motors, amputations) are the project's,
    `<leg>_<joint type>`, the same for every robot.
    """

    description: str = ""
    controller: str = ""
    robot: str = DEFAULT_ROBOT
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
    try:  # bounded before Drake parses it: size, nesting, aliases (`yaml_limits`)
        label = f"scenario file {path}"
        check_yaml_limits(read_limited_text(path, label), label)
        data = yaml_load_file(str(path))
    except YamlLimitError as error:
        raise ScenarioError(str(error)) from None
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
    except Exception as error:
        raise _invalid(name, str(path), _read_yaml(path)[name], error) from None
    if text is not None:
        try:
            check_yaml_limits(text, "--scenario-text")
            scenario = yaml_load_typed(schema=Scenario, data=text, defaults=scenario)
        except YamlLimitError as error:
            raise ScenarioError(str(error)) from None
        except Exception as error:
            raise _invalid(name, "--scenario-text", text, error) from None
    validate_scenario(scenario)
    return scenario


def _invalid(name: str, source: str, given: dict | str, error: Exception) -> ScenarioError:
    """The error of a scenario Drake could not read, naming the field that failed and the
    shape it takes (Drake's own message names neither, e.g. "0.3" for `friction: 0.3`)."""
    import yaml

    try:
        values = yaml.safe_load(given) if isinstance(given, str) else given
    except yaml.YAMLError:
        values = None
    fields = {field.name: field.type for field in dataclasses.fields(Scenario)}
    if isinstance(values, dict):
        for key, value in values.items():
            if key not in fields:
                return ScenarioError(
                    f"invalid scenario {name!r} in {source}: unknown field {key!r}; valid "
                    f"fields: {', '.join(fields)}"
                )
            try:
                yaml_load_typed(schema=Scenario, data=yaml.safe_dump({key: value}))
            except Exception:
                return ScenarioError(
                    f"invalid scenario {name!r} in {source}: {key} must be "
                    f"{_shape(fields[key])}, got {value!r}"
                )
    return ScenarioError(f"invalid scenario {name!r} in {source}: {_one_line(error)}")


def _shape(kind: object) -> str:
    """How a field of type `kind` is written in YAML, e.g. {times_s: [...], values: [...]}."""
    if dataclasses.is_dataclass(kind):
        return (
            "{"
            + ", ".join(f"{f.name}: {_value_shape(f.type)}" for f in dataclasses.fields(kind))
            + "}"
        )
    if getattr(kind, "__origin__", None) is list:
        (item,) = kind.__args__
        return f"a list of {_shape(item)}"
    names = {float: "a number", int: "an integer", str: "a text", bool: "true or false"}
    return names.get(kind, f"a mapping of {getattr(kind, '__name__', kind)} fields")


def _value_shape(kind: object) -> str:
    return "[...]" if getattr(kind, "__origin__", None) is list else "..."


def mirror_scenario(scenario: Scenario) -> Scenario:
    """The scenario mirrored across the robot's sagittal plane (y -> -y): lateral forces
    reversed, faults and amputations moved to the other side, a blocked hip-roll angle
    negated. Friction and the forward command are their own mirror images."""
    robot = robot_description(scenario.robot)
    mirrored = copy.deepcopy(scenario)
    for push in mirrored.pushes:
        push.force_N = [push.force_N[0], -push.force_N[1], push.force_N[2]]
        push.random_yaw_deg = [-angle for angle in reversed(push.random_yaw_deg)]
    for fault in mirrored.motor_faults:
        fault.joint = mirrored_name(fault.joint)
        if fault.angle_rad is not None and robot.mirror_negates(fault.joint):
            fault.angle_rad = -fault.angle_rad
    for amputation in mirrored.amputations:
        amputation.leg = mirrored_name(amputation.leg)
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


# Ranges of what a scenario may ask for (each block's own are in its module). A step
# beyond 10 ms is not an experiment with this robot but a way to make the physics diverge.
MAX_DURATION_S = MAX_TIME_S
MAX_TIME_STEP_S = 0.01
MAX_SEED = 2**31 - 1  # seeds are kept exactly in a float parameter and a torch seed
#: The most entries of a scenario's lists, each one a block of the diagram: the shipped
#: scenarios have up to 10 pushes, 3 blocked motors and 1 amputation.
MAX_LIST_ENTRIES = {"pushes": 1000, "motor_faults": 100, "amputations": 100}


def check_seed(seed: int) -> int:
    """Raises ScenarioError unless 0 <= seed <= MAX_SEED."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ScenarioError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    return seed


def check_duration(duration_s: float, name: str = "duration_s") -> float:
    """Raises ScenarioError unless 0 < duration_s <= MAX_DURATION_S: one bound for a
    scenario's duration_s and every program's --duration."""
    if isinstance(duration_s, bool) or not isinstance(duration_s, int | float):
        raise ScenarioError(f"{name} must be a number of seconds, got {duration_s!r}")
    if not 0 < duration_s <= MAX_DURATION_S:  # NaN too
        raise ScenarioError(
            f"{name} must be positive and at most {MAX_DURATION_S:g} s, got {duration_s}"
        )
    return duration_s


def validate_scenario(scenario: Scenario) -> None:
    """Raises ScenarioError naming the first impossible value and its valid range."""
    if scenario.robot not in robot_names():
        raise ScenarioError(
            f"unknown robot {scenario.robot!r}; valid robots: {', '.join(robot_names())}"
        )
    robot = robot_description(scenario.robot)
    for name, most in MAX_LIST_ENTRIES.items():  # before any entry is checked or built
        if len(getattr(scenario, name)) > most:
            count = len(getattr(scenario, name))
            raise ScenarioError(f"{name} has {count} entries; at most {most} in a scenario")
    check_duration(scenario.duration_s)
    if not scenario.plant_config.time_step > 0:
        raise ScenarioError("plant_config.time_step must be positive (the plant is discrete)")
    _check(scenario.plant_config.time_step, "plant_config.time_step", 0.0, MAX_TIME_STEP_S)
    try:
        check_plant_config(scenario.plant_config)
    except ValueError as error:
        raise ScenarioError(str(error)) from None
    _check_once_each(scenario)
    try:
        for part in (scenario.friction, *scenario.pushes):
            part.validate()
        for part in (*scenario.motor_faults, *scenario.amputations):
            part.validate(robot)  # names and limits are the robot's
        scenario.command.validate()
    except ConfigError as error:
        raise ScenarioError(str(error)) from None


def _check_once_each(scenario: Scenario) -> None:
    """Raises ScenarioError where a leg is amputated twice or a joint blocked twice (each is
    one block of the diagram, named by its leg or joint)."""
    for kind, names, what in (
        ("amputations", [part.leg for part in scenario.amputations], "leg"),
        ("motor_faults", [part.joint for part in scenario.motor_faults], "joint"),
    ):
        twice = sorted({name for name in names if names.count(name) > 1})
        if twice:
            raise ScenarioError(
                f"{kind}: {what} {', '.join(twice)} given more than once; each {what} at most "
                f"once (its one {'loss' if what == 'leg' else 'blocked interval'})"
            )


def _check(value: float, name: str, low: float, high: float) -> None:
    try:
        check_number(value, name, low, high)
    except ConfigError as error:
        raise ScenarioError(str(error)) from None
