"""`SpotMicroEnv`: a scenario diagram as a Gymnasium environment, on Drake's `DrakeGymEnv`.

One `step` is one 50 Hz control period, stepped as `EpisodeRunner` steps an episode: the
action is held by the controller slot's `ActionController` from the boundary on, the
simulator advances one period, and the context perturbations (friction, blocked motors,
amputation) are applied at the new boundary before it is observed. So an episode stepped
here with a sequence of actions is the episode `simulate` runs with the same joint targets.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    MakeRenderEngineVtk,
    Meshcat,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.gym import DrakeGymEnv
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, State, System
from pydrake.systems.sensors import CameraInfo

from drake_metaloco.blocks.controllers.base import CONTROL_PERIOD_S, JointTargetController
from drake_metaloco.blocks.observation import base_index, observation_names, reward_indices
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import (
    CAMERA_OFFSET_M,
    CAMERA_TARGET_HEIGHT_M,
    DIVERGENCE_SPEED_MPS,
    follow_with_camera,
    has_fallen,
)
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_reward
from drake_metaloco.robots import RobotDescription, robot_description
from drake_metaloco.scenario import (
    Scenario,
    ScenarioError,
    check_seed,
    load_scenario,
    scenario_names,
    validate_scenario,
)

RENDER_MODES = ("human", "meshcat", "rgb_array")
#: The rgb_array frame (pixels) and the camera's vertical field of view (rad).
FRAME_WIDTH, FRAME_HEIGHT, FIELD_OF_VIEW_RAD = 320, 240, np.pi / 3
_RENDERER = "drake_metaloco_gym"
# The base's translational velocity in the observation (forward, lateral, vertical).
_BASE_VELOCITY = slice(base_index("forward_velocity"), base_index("vertical_velocity") + 1)


def joint_targets(action: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The joint targets (rad) of a normalised action: -1 is `lower`, +1 `upper`, clipped."""
    clipped = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    return lower + (clipped + 1.0) * 0.5 * (upper - lower)


def normalised_action(targets: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The inverse of `joint_targets` inside the box."""
    return 2.0 * (np.asarray(targets, dtype=float) - lower) / (upper - lower) - 1.0


class ActionController(JointTargetController):
    """The controller slot filled by the environment: at each 50 Hz boundary it takes the
    normalised action on its `action` input (the diagram's exported input) as the joint
    targets it holds until the next one.

    .. pydrake_system::

        name: ActionController
        input_ports:
        - observation
        - commanded_forward_velocity
        - action
        output_ports:
        - desired_joint_positions
    """

    def __init__(
        self, lower: np.ndarray, upper: np.ndarray, *, robot: RobotDescription | None = None
    ) -> None:
        super().__init__(robot=robot)
        self.lower, self.upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self._action_port = self.DeclareVectorInputPort("action", self.robot.num_joints)

    def NextAction(self, context: Context, history: np.ndarray, state: State) -> np.ndarray:
        return joint_targets(self._action_port.Eval(context), self.lower, self.upper)


def resolve_scenario(scenario: str | Scenario) -> Scenario:
    """A `Scenario`, a shipped scenario's name, or YAML text (overriding `default`, as
    `simulate --scenario-text` does); ScenarioError naming the valid names otherwise."""
    if isinstance(scenario, Scenario):
        validate_scenario(scenario)
        return scenario
    if not isinstance(scenario, str):
        raise ScenarioError(
            f"scenario must be a name, a Scenario or YAML text, got {type(scenario).__name__}"
        )
    if scenario in scenario_names() or not (":" in scenario or "\n" in scenario):
        return load_scenario(scenario)  # an unknown name is refused with the valid ones
    return load_scenario("default", text=scenario)


def default_env_mpc_config() -> MpcConfig:
    """The MPC settings training uses: its reward and action box are the environment's."""
    from drake_metaloco.programs.train_recipe import default_mpc_config

    return default_mpc_config()


class SpotMicroEnv(DrakeGymEnv):
    """The SpotMicro in a scenario, one 50 Hz control step per `step`.

    - action: the robot's joint targets (12) normalised to [-1, 1] over the action box
      (the robot's `action_limits` of `mpc_config`'s half range and centre);
    - observation: the values of `blocks.observation` (34: `observation_names(robot)`);
    - reward: `mpc_config`'s walking reward (the planner's, `make_reward`) of the state
      reached, at the command given when the action was taken;
    - terminated: a fall (`episode.has_fallen`); truncated: the scenario's duration, or
      a divergence of the physics (``info["diverged"]``, the previous observation kept).

    `reset(seed=s)` gives the episode `EpisodeRunner.run(seed=s)` gives; without a seed
    the episode seed is drawn from the environment's generator. `render_mode`:
    "rgb_array" (a frame from a camera following the robot, `FRAME_WIDTH` x
    `FRAME_HEIGHT`), "human" (live in Meshcat) or "meshcat" (the episode so far as a
    Meshcat replay, published by `render()`).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 1 / CONTROL_PERIOD_S}

    def __init__(
        self,
        scenario: str | Scenario = "default",
        *,
        mpc_config: MpcConfig | None = None,
        render_mode: str | None = None,
        meshcat: Meshcat | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: {RENDER_MODES}")
        self.scenario = resolve_scenario(scenario)
        self.mpc_config = mpc_config or default_env_mpc_config()
        robot = robot_description(self.scenario.robot)
        lower, upper = robot.action_limits(
            self.mpc_config.action_half_range, self.mpc_config.nominal_joint_positions
        )
        self.walking_reward = make_reward(self.mpc_config, reward_indices(robot))
        if render_mode in ("human", "meshcat") and meshcat is None:
            from drake_metaloco.programs.simulate import shared_meshcat

            meshcat = shared_meshcat()
        self.systems = MakeScenarioDiagram(
            self.scenario,
            ActionController(lower, upper, robot=robot),
            meshcat=meshcat if render_mode in ("human", "meshcat") else None,
            name="spotmicro_gym",
        )
        if render_mode == "rgb_array":  # before the simulator makes its context
            self.systems.scene_graph.AddRenderer(
                _RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams())
            )
        self.num_steps = int(round(self.scenario.duration_s / CONTROL_PERIOD_S))
        observation_size = len(observation_names(robot))
        # DrakeGymEnv writes into `self.metadata`: an instance's copy, not the class's.
        self.metadata = dict(SpotMicroEnv.metadata)
        super().__init__(
            simulator=Simulator(self.systems.diagram),
            time_step=CONTROL_PERIOD_S,
            action_space=spaces.Box(-1.0, 1.0, (robot.num_joints,), dtype=np.float32),
            observation_space=spaces.Box(-np.inf, np.inf, (observation_size,), np.float64),
            reward=self._reward,
            action_port_id="action",
            observation_port_id="observation",
            reset_handler=self._reset_to_seed,
        )
        self.metadata["render_modes"] = list(RENDER_MODES)
        self.render_mode = render_mode
        self.episode_seed: int | None = None
        self._steps = 0
        self._command = 0.0
        self._last_observation = np.zeros(observation_size)
        self._camera: ColorRenderCamera | None = None
        self._recorded_times: list[float] = []
        self._recorded_positions: list[np.ndarray] = []
        self._base = self.systems.plant.GetBodyByName(robot.base_body)

    # -- the Gymnasium interface ----------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """Starts an episode from the nominal stance; a seed seeds every random system."""
        if seed is not None:
            check_seed(seed)
        observation, _ = super().reset(seed=seed, options=options)
        self._last_observation = observation
        self._command = float(self._command_at(self.simulator.get_context()))
        return observation, self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One 50 Hz control period with `action` held (normalised joint targets)."""
        context = self.simulator.get_mutable_context()
        self._command = float(self._command_at(context))
        # DrakeGymEnv advances to time + time_step: a step that lands exactly on the
        # runner's boundary (k + 1) * period (Sterbenz: the difference is exact). Summed
        # periods drift by ulps, and a boundary an ulp late handles that tick's events early.
        self.time_step = (self._steps + 1) * CONTROL_PERIOD_S - context.get_time()
        observation, _, _, truncated, _ = super().step(np.asarray(action, dtype=float))
        if truncated:  # DrakeGymEnv caught the solver failing
            return self._diverged()
        self.systems.ApplyContextPerturbations(context)  # at the new boundary, as the runner
        observation = self.observation_port.Eval(context)
        if not _is_sound(observation):
            return self._diverged()
        self._steps += 1
        self._last_observation = observation
        self._record(context)
        reward = self._reward(self.simulator.get_system(), context)
        terminated = has_fallen(observation)
        truncated = self._steps >= self.num_steps
        return observation, reward, terminated, truncated, self._info()

    def render(self) -> np.ndarray | None:
        """rgb_array: a (FRAME_HEIGHT, FRAME_WIDTH, 3) uint8 frame; human: a Meshcat
        publish of the present state; meshcat: the episode so far as a Meshcat replay."""
        if self.render_mode == "rgb_array":
            return self._render_frame()
        if self.render_mode == "human":
            return super().render()
        if self.render_mode == "meshcat":
            self._publish_replay()
        return None

    # -- the pieces -----------------------------------------------------------------------

    def _reset_to_seed(self, simulator: Simulator, context: Context, seed: int | None) -> None:
        """DrakeGymEnv's reset handler: the runner's reset (the context is already the
        default one), then the perturbations of t = 0."""
        systems = self.systems
        self.episode_seed = seed if seed is not None else int(self.np_random.integers(2**31))
        systems.SetSeed(context, self.episode_seed)
        self.action_port.FixValue(context, np.zeros(self.systems.robot.num_joints))
        if systems.visualizer is not None:
            systems.visualizer.DeleteRecording()
            systems.visualizer.StartRecording(False)
            for perturbation in systems.context_perturbations:
                if hasattr(perturbation, "ShowInMeshcat"):
                    perturbation.ShowInMeshcat()
        simulator.Initialize()
        systems.ApplyContextPerturbations(context)
        self._steps = 0
        self._recorded_times, self._recorded_positions = [], []
        self._record(context)

    def _reward(self, system: System, context: Context) -> float:
        """The walking reward of the present state at the command of the last boundary."""
        state = torch.as_tensor(self.observation_port.Eval(context))
        return float(self.walking_reward(state, self._command))

    def _command_at(self, context: Context) -> float:
        command = self.systems.command
        return command.get_output_port().Eval(command.GetMyContextFromRoot(context))[0]

    def _diverged(self) -> tuple[np.ndarray, float, bool, bool, dict]:
        """DrakeGymEnv's answer to a solver failure, for any unsound state: the previous
        observation, no reward, truncated."""
        return self._last_observation, 0.0, False, True, self._info() | {"diverged": True}

    def base_position(self) -> np.ndarray:
        """The base origin in the world frame (m)."""
        plant = self.systems.plant
        plant_context = plant.GetMyContextFromRoot(self.simulator.get_context())
        return plant.EvalBodyPoseInWorld(plant_context, self._base).translation().copy()

    def _info(self) -> dict:
        return {
            "time_s": self.simulator.get_context().get_time(),
            "base_position": self.base_position(),
            "commanded_forward_velocity": self._command,
            "seed": self.episode_seed,
        }

    def _record(self, context: Context) -> None:
        if self.systems.visualizer is not None:
            self._recorded_times.append(context.get_time())
            self._recorded_positions.append(self.base_position())

    def _publish_replay(self) -> None:
        visualizer = self.systems.visualizer
        visualizer.StopRecording()
        follow_with_camera(
            self.systems.meshcat,
            visualizer.get_mutable_recording(),
            np.asarray(self._recorded_times),
            np.asarray(self._recorded_positions),
        )
        visualizer.PublishRecording()
        visualizer.StartRecording(False)

    def _render_frame(self) -> np.ndarray:
        """A frame from a camera at the replay's offset from the base, looking at it."""
        scene_graph = self.systems.scene_graph
        scene_graph_context = scene_graph.GetMyContextFromRoot(self.simulator.get_context())
        if self._camera is None:
            core = RenderCameraCore(
                _RENDERER,
                CameraInfo(FRAME_WIDTH, FRAME_HEIGHT, FIELD_OF_VIEW_RAD),
                ClippingRange(0.01, 20.0),
                RigidTransform(),
            )
            self._camera = ColorRenderCamera(core, False)
        x, y, _ = self.base_position()
        target = np.array([x, y, CAMERA_TARGET_HEIGHT_M])
        query = scene_graph.get_query_output_port().Eval(scene_graph_context)
        image = query.RenderColorImage(
            self._camera,
            scene_graph.world_frame_id(),
            _looking_at(target + CAMERA_OFFSET_M, target),
        )
        return np.array(image.data[:, :, :3])


def _looking_at(eye: np.ndarray, target: np.ndarray) -> RigidTransform:
    """The pose of a Drake camera (z forward, y down) at `eye` looking at `target`."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return RigidTransform(RotationMatrix(np.column_stack([right, down, forward])), eye)


def _is_sound(observation: np.ndarray) -> bool:
    """The runner's soundness test on the observation: finite, the base not faster than
    `DIVERGENCE_SPEED_MPS` (the observation's velocities are the base's, rotated)."""
    return bool(np.all(np.isfinite(observation))) and (
        np.linalg.norm(observation[_BASE_VELOCITY]) <= DIVERGENCE_SPEED_MPS
    )
