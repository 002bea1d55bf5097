"""The stepping loop: one episode of a scenario diagram, at the 50 Hz control boundaries.

Between `AdvanceTo` calls the loop applies the perturbations that must change the
plant's or SceneGraph's context (friction, blocked motors, amputation) and logs the
transition (s, a, s′) the learning uses.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
import torch
from pydrake.geometry import Meshcat, MeshcatAnimation
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context

from drake_metaloco.blocks.controllers.base import CONTROL_PERIOD_S
from drake_metaloco.blocks.observation import base_index
from drake_metaloco.diagram import ScenarioDiagram
from drake_metaloco.learning.planning.reward import FALL_TILT

# Where roll, pitch and the forward velocity sit in any robot's observation.
ROLL, PITCH, FORWARD_VELOCITY = (base_index(n) for n in ("roll", "pitch", "forward_velocity"))

# Beyond this base speed the state is not a robot's any more but a numerical blow-up:
# 100 times the commanded 0.5 m/s, and more than a fall from 100 m reaches.
DIVERGENCE_SPEED_MPS = 50.0


@dataclasses.dataclass
class EpisodeLog:
    """What an episode did, sampled at the 50 Hz control boundaries.

    `observations` has one more row than `actions`: observation k is the state in which
    action k was chosen, observation k + 1 the state it led to.
    """

    times_s: np.ndarray  # (T + 1,)
    observations: np.ndarray  # (T + 1, 34) for a 12-joint robot
    actions: np.ndarray  # (T, joints) desired joint positions
    commands: np.ndarray  # (T,) commanded forward velocity
    base_positions: np.ndarray  # (T + 1, 3) world frame
    fell_at_s: float | None
    wall_time_s: float
    extras: dict = dataclasses.field(default_factory=dict)  # controller-specific time series
    #: When the physics diverged (a non-finite state, a solver failure or a base faster
    #: than DIVERGENCE_SPEED_MPS); the log ends at the last sound state before it.
    diverged_at_s: float | None = None

    @property
    def diverged(self) -> bool:
        return self.diverged_at_s is not None

    @property
    def fell(self) -> bool:
        return self.fell_at_s is not None

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0])


def has_fallen(observation: np.ndarray) -> bool:
    return abs(observation[ROLL]) > FALL_TILT or abs(observation[PITCH]) > FALL_TILT


class EpisodeRunner:
    """Runs episodes of one built scenario, reusing its diagram and simulator."""

    def __init__(self, systems: ScenarioDiagram) -> None:
        self.systems = systems
        self._simulator = Simulator(systems.diagram)
        self._default_context = systems.diagram.CreateDefaultContext()
        base = systems.plant.GetBodyByName(systems.robot.base_body)
        self._base_position = slice(
            base.floating_positions_start() + 4, base.floating_positions_start() + 7
        )
        self._base_velocity = slice(
            base.floating_velocities_start_in_v() + 3, base.floating_velocities_start_in_v() + 6
        )

    @property
    def simulator(self) -> Simulator:
        return self._simulator

    def run(
        self,
        *,
        duration_s: float,
        seed: int = 0,
        stop_on_fall: bool = True,
        record: bool = False,
        step_callback: Callable[[int, Context], None] | None = None,
    ) -> EpisodeLog:
        """Simulates from the nominal stance for `duration_s`, or until a fall, where the
        authors' code ends an episode too (unless `stop_on_fall` is False).

        `step_callback(step, root_context)` is called at every control boundary, after
        the context perturbations (e.g. to collect controller diagnostics).
        """
        recording = record and self.systems.visualizer is not None
        self._reset(seed, recording)
        trace = _Trace()
        start = time.perf_counter()
        self._step_through(trace, duration_s, stop_on_fall, step_callback)
        wall_time_s = time.perf_counter() - start
        controller_context = self.systems.controller.GetMyContextFromRoot(
            self._simulator.get_context()
        )
        diagnostics = getattr(self.systems.controller, "Diagnostics", None)
        extras = diagnostics(controller_context) if diagnostics is not None else {}
        if recording:
            self._publish_recording(trace)
        return EpisodeLog(
            times_s=np.asarray(trace.times),
            observations=np.asarray(trace.observations),
            actions=np.asarray(trace.actions).reshape(-1, self.systems.robot.num_joints),
            commands=np.asarray(trace.commands),
            base_positions=np.asarray(trace.positions),
            fell_at_s=trace.fell_at_s,
            wall_time_s=wall_time_s,
            extras=extras,
            diverged_at_s=trace.diverged_at_s,
        )

    def _reset(self, seed: int, recording: bool) -> None:
        systems = self.systems
        context = self._simulator.get_mutable_context()
        context.SetTimeStateAndParametersFrom(self._default_context)
        systems.SetSeed(context, seed)
        if recording:
            systems.visualizer.DeleteRecording()
            systems.visualizer.StartRecording(False)
        # Visible from t = 0 in the recording, until an amputation hides a part.
        for perturbation in systems.context_perturbations:
            if hasattr(perturbation, "ShowInMeshcat"):
                perturbation.ShowInMeshcat()
        self._simulator.Initialize()

    def _step_through(
        self,
        trace: _Trace,
        duration_s: float,
        stop_on_fall: bool,
        step_callback: Callable[[int, Context], None] | None,
    ) -> None:
        """The 50 Hz loop: perturb, log, advance, until the end, a fall or a divergence."""
        systems = self.systems
        context = self._simulator.get_mutable_context()
        plant_context = systems.plant.GetMyContextFromRoot(context)
        observation_port = systems.observation.get_output_port()
        observation_context = systems.observation.GetMyContextFromRoot(context)
        action_port = systems.controller.GetOutputPort("desired_joint_positions")
        controller_context = systems.controller.GetMyContextFromRoot(context)
        command_port = systems.command.get_output_port()
        command_context = systems.command.GetMyContextFromRoot(context)
        num_steps = int(round(duration_s / CONTROL_PERIOD_S))
        for step in range(num_steps + 1):
            if step > 0 and not self._is_sound(plant_context):
                trace.diverged_at_s = context.get_time()
                trace.commands.pop()  # the last transition ends in an unsound state: drop it
                trace.actions.pop()
                return
            systems.ApplyContextPerturbations(context)
            if step_callback is not None:
                step_callback(step, context)
            observation = observation_port.Eval(observation_context).copy()
            position = systems.plant.GetPositions(plant_context)[self._base_position].copy()
            trace.add_boundary(context.get_time(), observation, position)
            if has_fallen(observation) and trace.fell_at_s is None:
                trace.fell_at_s = context.get_time()
                if stop_on_fall:
                    return
            if step == num_steps:
                return
            trace.commands.append(command_port.Eval(command_context)[0])
            try:
                self._simulator.AdvanceTo((step + 1) * CONTROL_PERIOD_S)
            except RuntimeError as error:
                if not is_physics_failure(error):
                    raise
                trace.diverged_at_s = context.get_time()
                trace.commands.pop()
                return
            # The action chosen at the previous boundary, held until this one.
            trace.actions.append(action_port.Eval(controller_context).copy())

    def _is_sound(self, plant_context: Context) -> bool:
        plant = self.systems.plant
        state = plant.GetPositionsAndVelocities(plant_context)
        base_velocity = plant.GetVelocities(plant_context)[self._base_velocity]
        return bool(np.all(np.isfinite(state))) and (
            np.linalg.norm(base_velocity) <= DIVERGENCE_SPEED_MPS
        )

    def _publish_recording(self, trace: _Trace) -> None:
        visualizer, meshcat = self.systems.visualizer, self.systems.meshcat
        visualizer.StopRecording()
        if meshcat is not None:
            follow_with_camera(
                meshcat,
                visualizer.get_mutable_recording(),
                np.asarray(trace.times),
                np.asarray(trace.positions),
            )
        visualizer.PublishRecording()


@dataclasses.dataclass
class _Trace:
    """What an episode has logged so far, at the control boundaries."""

    times: list[float] = dataclasses.field(default_factory=list)
    observations: list[np.ndarray] = dataclasses.field(default_factory=list)
    positions: list[np.ndarray] = dataclasses.field(default_factory=list)
    actions: list[np.ndarray] = dataclasses.field(default_factory=list)
    commands: list[float] = dataclasses.field(default_factory=list)
    fell_at_s: float | None = None
    diverged_at_s: float | None = None

    def add_boundary(self, time_s: float, observation: np.ndarray, position: np.ndarray) -> None:
        self.times.append(time_s)
        self.observations.append(observation)
        self.positions.append(position)


#: What Drake's discrete solvers say when the physics fails (e.g. SAP's "Hessian ... is
#: NaN"); any other RuntimeError (a controller's, out of memory) is not a divergence.
PHYSICS_FAILURE_WORDS = ("nan", "hessian", "sap", "solver", "converge", "contact", "finite")


def is_physics_failure(error: RuntimeError) -> bool:
    """Whether a RuntimeError raised while advancing the simulator is the physics failing
    (a divergence, reported as such) rather than a fault of the program."""
    if isinstance(error, torch.OutOfMemoryError):
        return False
    message = str(error).lower()
    return any(word in message for word in PHYSICS_FAILURE_WORDS)


#: Where the replay's camera sits relative to the base it follows (m, world axes: behind
#: and to the right of the robot, above it), about 0.55 m away: the 0.2 m body then spans
#: over a third of the view, a missing lower leg is plain to see, and the ground's grid
#: (`diagram.AddGroundLines`) is seen steeply enough to show.
CAMERA_OFFSET_M = (-0.2, -0.4, 0.3)
#: The height the camera looks at: about the walking base's, so the robot is mid-view.
CAMERA_TARGET_HEIGHT_M = 0.12
#: Seconds the followed base position is averaged over, so the view glides instead of
#: shaking with every step.
CAMERA_SMOOTHING_S = 0.5
#: What moves under the camera: the Drake scene and Meshcat's grid.
TRACKED_PATHS = ("/drake", "/Grid")


def follow_with_camera(
    meshcat: Meshcat, animation: MeshcatAnimation, times_s: np.ndarray, base_xyz: np.ndarray
) -> None:
    """A tracking shot: the recording keeps the base's smoothed x, y at the origin by
    moving the scene (and its grid) under a fixed camera, which looks at the origin.

    Moving the camera itself cannot work in a saved replay: Meshcat's orbit controls
    aim at a fixed world point, so a moving camera loses the robot. The ground and grid
    slide by as the robot walks; the viewer can still orbit and zoom around it.
    """
    if len(times_s) == 0:
        return
    meshcat.SetCameraPose(CAMERA_OFFSET_M, (0.0, 0.0, CAMERA_TARGET_HEIGHT_M))
    width = max(1, int(round(CAMERA_SMOOTHING_S / CONTROL_PERIOD_S)))
    padded = np.pad(base_xyz[:, :2], ((width // 2, width - 1 - width // 2), (0, 0)), mode="edge")
    kernel = np.ones(width) / width
    smoothed = np.column_stack([np.convolve(padded[:, i], kernel, mode="valid") for i in (0, 1)])
    for time_s, (x, y) in zip(times_s, smoothed, strict=True):
        for path in TRACKED_PATHS:
            animation.SetTransform(animation.frame(time_s), path, RigidTransform([-x, -y, 0.0]))


def episode_metrics(log: EpisodeLog) -> dict:
    """The metrics every controller reports (see `simulate --metrics-json`)."""
    start, end = log.base_positions[0], log.base_positions[-1]
    elapsed = max(log.duration_s, 1e-9)
    if len(log.actions) >= 4:
        jerk = np.diff(log.actions, n=3, axis=0) / CONTROL_PERIOD_S**3
        jerk_rms = float(np.sqrt(np.mean(jerk**2)))
    else:
        jerk_rms = 0.0
    forward_velocity = log.observations[:, FORWARD_VELOCITY]
    metrics = {
        "duration_s": round(log.duration_s, 6),
        "distance_m": float(end[0] - start[0]),
        "lateral_drift_m": float(end[1] - start[1]),
        "fell": log.fell,
        "fell_at_s": log.fell_at_s,
        "mean_forward_velocity_mps": float((end[0] - start[0]) / elapsed),
        "max_abs_roll_rad": float(np.max(np.abs(log.observations[:, ROLL]))),
        "max_abs_pitch_rad": float(np.max(np.abs(log.observations[:, PITCH]))),
        "desired_joint_jerk_rms": jerk_rms,
        "wall_time_s": log.wall_time_s,
        "realtime_factor": log.duration_s / max(log.wall_time_s, 1e-9),
    }
    if log.diverged:  # only then, so that study tables keep their columns
        metrics |= {"diverged": True, "diverged_at_s": log.diverged_at_s}
    metrics |= {key: value for key, value in log.extras.items() if np.isscalar(value)}
    if len(log.commands) and np.ptp(log.commands) > 0:
        error = forward_velocity[1:] - log.commands
        metrics["velocity_rmse_mps"] = float(np.sqrt(np.mean(error**2)))
    return metrics
