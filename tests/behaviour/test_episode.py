"""What the stepping loop reports of an episode: the metrics every behaviour test and
study judges by, the fall and divergence tests, and the replay's tracking camera."""

import base64
import math
import re

import numpy as np
import pytest
import torch
import umsgpack
from pydrake.geometry import Meshcat

from drake_metaloco.episode import (
    CAMERA_OFFSET_M,
    CAMERA_TARGET_HEIGHT_M,
    FORWARD_VELOCITY,
    PITCH,
    ROLL,
    TRACKED_PATHS,
    EpisodeLog,
    episode_metrics,
    follow_with_camera,
    has_fallen,
    is_physics_failure,
)
from drake_metaloco.learning.planning.reward import FALL_TILT

DT = 0.02


def _log(actions: np.ndarray, *, commands=None, **fields) -> EpisodeLog:
    """A log of len(actions) steps; the base walks 0.5 m forward and 0.3 m to the right."""
    steps = len(actions)
    times = DT * np.arange(steps + 1)
    observations = np.zeros((steps + 1, 34))
    positions = np.column_stack(
        [
            np.linspace(1.0, 1.5, steps + 1),
            np.linspace(2.0, 1.7, steps + 1),
            np.full(steps + 1, 0.2),
        ]
    )
    positions[1:-1, :2] += 0.05  # the start and the end count, not the way between
    values = dict(
        times_s=times,
        observations=observations,
        actions=actions,
        commands=np.full(steps, 0.3) if commands is None else np.asarray(commands),
        base_positions=positions,
        fell_at_s=None,
        wall_time_s=DT * steps / 2.0,
    )
    return EpisodeLog(**(values | fields))


def test_the_metrics_are_what_the_episode_did():
    steps = 4
    t = DT * np.arange(steps)
    actions = np.zeros((steps, 12))
    actions[:, 2] = 5.0 * t**3  # one joint with a constant jerk of 30 rad/s³
    log = _log(actions, extras={"mpc_step_ms_median": 3.5, "condition_likelihoods": np.eye(2)})
    log.observations[:, ROLL] = [0.1, -0.3, 0.2, 0.0, 0.1]
    log.observations[:, PITCH] = [0.0, 0.05, -0.15, 0.1, 0.0]
    metrics = episode_metrics(log)
    duration = DT * steps
    assert metrics == {
        "duration_s": pytest.approx(duration),
        "distance_m": pytest.approx(0.5),
        "lateral_drift_m": pytest.approx(-0.3),
        "fell": False,
        "fell_at_s": None,
        "mean_forward_velocity_mps": pytest.approx(0.5 / duration),
        "max_abs_roll_rad": pytest.approx(0.3),
        "max_abs_pitch_rad": pytest.approx(0.15),
        # Over joints and steps: one joint of twelve at 30 rad/s³.
        "desired_joint_jerk_rms": pytest.approx(30.0 / math.sqrt(12.0)),
        "wall_time_s": pytest.approx(duration / 2.0),
        "realtime_factor": pytest.approx(2.0),
        "mpc_step_ms_median": 3.5,  # scalar extras only
    }


def test_fewer_than_four_actions_have_no_jerk_and_the_duration_is_rounded_to_the_microsecond():
    log = _log(np.ones((3, 12)))
    log.times_s[-1] += 4e-7
    metrics = episode_metrics(log)
    assert metrics["desired_joint_jerk_rms"] == 0.0
    assert metrics["duration_s"] == round(3 * DT, 6)


def test_the_velocity_error_is_reported_where_the_command_changes():
    commands = [0.2, 0.2, 0.7, 0.7]
    log = _log(np.zeros((4, 12)), commands=commands)
    log.observations[1:, FORWARD_VELOCITY] = np.asarray(commands) + [0.1, -0.1, 0.1, -0.1]
    assert episode_metrics(log)["velocity_rmse_mps"] == pytest.approx(0.1)
    steady = _log(np.zeros((4, 12)), commands=[0.5] * 4)
    assert "velocity_rmse_mps" not in episode_metrics(steady)


def test_a_diverged_episode_says_when():
    metrics = episode_metrics(_log(np.zeros((4, 12)), diverged_at_s=0.06))
    assert metrics["diverged"] is True and metrics["diverged_at_s"] == 0.06


def test_a_tilt_of_exactly_the_fall_angle_is_not_a_fall():
    observation = np.zeros(34)
    for index in (ROLL, PITCH):
        for sign in (1.0, -1.0):
            observation[:] = 0.0
            observation[index] = sign * FALL_TILT
            assert not has_fallen(observation)
            observation[index] = sign * (FALL_TILT + 1e-6)
            assert has_fallen(observation)


def test_running_out_of_memory_is_not_the_physics_failing():
    assert not is_physics_failure(torch.OutOfMemoryError("CUDA out of memory"))
    assert is_physics_failure(RuntimeError("SAP solver failed to converge"))


class _Animation:
    """What `follow_with_camera` writes to: frames at 50 per second, transforms by path."""

    def __init__(self):
        self.transforms = {}

    def frame(self, time_s):
        return int(round(time_s / DT))

    def SetTransform(self, frame, path, transform):
        self.transforms[frame, path] = transform.translation()


class _Meshcat:
    def SetCameraPose(self, camera_in_world, target_in_world):
        self.camera_pose = (tuple(camera_in_world), tuple(target_in_world))


def test_the_replay_camera_keeps_the_smoothed_base_at_the_origin():
    times = DT * np.arange(101)
    walk = np.column_stack([0.5 * times, 0.01 * (-1.0) ** np.arange(101), np.full(101, 0.2)])
    meshcat, animation = _Meshcat(), _Animation()
    follow_with_camera(meshcat, animation, times, walk)
    assert meshcat.camera_pose == (CAMERA_OFFSET_M, (0.0, 0.0, CAMERA_TARGET_HEIGHT_M))
    for path in TRACKED_PATHS:
        # Mid-episode the moving average of a straight walk is the walk; the side-to-side
        # sway of one step is averaged out; the scene moves, never up or down.
        shift = animation.transforms[50, path]
        assert shift == pytest.approx([-0.5, 0.0, 0.0], abs=1e-3)
        # At the start the half window before it holds the first position (0.5 s, 25 steps).
        held = np.r_[np.full(12, walk[0, 0]), walk[:13, 0]]
        assert animation.transforms[0, path][0] == pytest.approx(-held.mean(), abs=1e-9)
    standing = np.array([[3.0, -2.0, 0.2]])
    still = _Animation()  # one sample
    follow_with_camera(meshcat, still, np.zeros(1), standing)
    assert still.transforms[0, TRACKED_PATHS[0]] == pytest.approx([-3.0, 2.0, 0.0])
    nothing = _Animation()
    follow_with_camera(_Meshcat(), nothing, np.zeros(0), np.zeros((0, 3)))
    assert nothing.transforms == {}


def _animations(meshcat: Meshcat) -> list[dict]:
    """The animations of the replay `meshcat` holds (its saved HTML's set_animation)."""
    animations = []
    for encoded in re.findall(r"base64,([A-Za-z0-9+/=]+)", meshcat.StaticHtml()):
        data = base64.b64decode(encoded)
        if b"set_animation" in data[:32]:
            animations += umsgpack.unpackb(data)["animations"]
    return animations


def test_an_episode_by_default_is_seed_0_stops_at_a_fall_and_records_nothing(build):
    side_blow = "pushes: [{start_s: 0.1, duration_s: 0.3, force_N: [0.0, 80.0, 0.0]}]"
    meshcat = Meshcat()
    runner = build("default", "random", text=side_blow, meshcat=meshcat)
    log = runner.run(duration_s=1.5)
    assert log.fell and log.times_s[-1] == log.fell_at_s
    assert np.array_equal(log.actions, runner.run(duration_s=1.5, seed=0).actions)
    assert _animations(meshcat) == []
    runner.run(duration_s=0.1, record=True)
    tracked = {animation["path"] for animation in _animations(meshcat)}
    assert set(TRACKED_PATHS) <= tracked  # the camera follows the base in the replay


def _kick(runner, step: int, velocity_index: int, value: float):
    """A step callback that sets one velocity of the robot's base (its spatial velocity
    in the plant's v, rotation first) at `step`."""
    plant = runner.systems.plant
    start = plant.GetBodyByName(runner.systems.robot.base_body).floating_velocities_start_in_v()

    def callback(now, root_context):
        if now == step:
            plant_context = plant.GetMyMutableContextFromRoot(root_context)
            v = plant.GetVelocities(plant_context)
            v[start + velocity_index] = value
            plant.SetVelocities(plant_context, v)

    return callback


@pytest.mark.parametrize("step", [0, 3])
def test_a_base_faster_than_the_divergence_speed_ends_the_episode(build, step):
    runner = build("default", "stand")
    kick = _kick(runner, step, 3, 80.0)
    flung = runner.run(duration_s=0.2, stop_on_fall=False, step_callback=kick)
    assert flung.diverged_at_s == pytest.approx((step + 1) * DT)
    assert len(flung.observations) == len(flung.actions) + 1 == step + 1
    # A spin of the base about the vertical is no speed of the base.
    spun = runner.run(duration_s=0.2, stop_on_fall=False, step_callback=_kick(runner, 3, 2, 60.0))
    assert not spun.diverged


def test_an_episode_logs_where_the_base_is_and_how_long_it_took(build):
    log = build("default", "stand").run(duration_s=0.1)
    assert log.base_positions.shape == (6, 3)
    assert 0.0 < log.wall_time_s < 60.0
