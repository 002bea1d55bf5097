"""Each block on its own context."""

import math

import numpy as np
import pytest
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_metaloco import robot
from drake_metaloco.blocks.command import VelocityCommandSource
from drake_metaloco.blocks.controllers import ControllerError, make_controller
from drake_metaloco.blocks.joint_pd import JointPdController
from drake_metaloco.blocks.observation import OBSERVATION_NAMES, Observation, observation_from_state
from drake_metaloco.blocks.perturbations.push import BaseForceSchedule, PushConfig
from drake_metaloco.blocks.plant import AddSpotMicro
from drake_metaloco.blocks.schedule import piecewise_linear


def tick(system, context):
    """Runs the system's periodic discrete update once, as a Simulator would."""
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().value())


def test_joint_pd_holds_its_torque_between_ticks_and_clips():
    kp, kd = np.full(2, 10.0), np.full(2, 0.5)
    pd = JointPdController(kp, kd, torque_limit=3.0)
    context = pd.CreateDefaultContext()
    pd.GetInputPort("estimated_state").FixValue(context, [0.0, 0.0, 0.0, 2.0])
    pd.GetInputPort("desired_joint_positions").FixValue(context, [0.1, 1.0])
    assert np.all(pd.GetOutputPort("control").Eval(context) == 0.0)  # nothing until a tick
    tick(pd, context)
    torque = pd.GetOutputPort("control").Eval(context)
    assert torque[0] == pytest.approx(10.0 * 0.1)
    assert torque[1] == pytest.approx(3.0)  # 10·1 − 0.5·2 = 9 clipped to 3
    pd.GetInputPort("desired_joint_positions").FixValue(context, [0.0, 0.0])
    assert torque[0] == pytest.approx(pd.GetOutputPort("control").Eval(context)[0])  # held


def test_joint_pd_runs_at_250_hz():
    pd = JointPdController(np.ones(12), np.ones(12), 3.0)
    attribute = pd.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attribute.period_sec() == pytest.approx(1 / 250)
    assert attribute.offset_sec() == 0.0


def test_observation_layout_and_values():
    assert len(OBSERVATION_NAMES) == 34
    rpy = RollPitchYaw(0.1, -0.2, math.pi / 2)
    quaternion = rpy.ToQuaternion().wxyz()
    q_base = np.concatenate([quaternion, [1.0, 2.0, 0.18]])
    v_base = np.concatenate([[0.0, 0.0, 0.3], [0.0, 0.5, -0.1]])  # ω_W, v_W
    observation = Observation(
        observation_from_state(q_base, v_base, np.arange(12.0), -np.arange(12.0))
    )
    assert observation.front_left_hip_roll_q == 0.0
    assert observation.rear_right_knee_v == -11.0
    assert [observation.roll, observation.pitch, observation.yaw] == pytest.approx(
        [0.1, -0.2, math.pi / 2]
    )
    # Facing +y, moving +y at 0.5 m/s is forward.
    assert observation.forward_velocity == pytest.approx(0.5)
    assert observation.lateral_velocity == pytest.approx(0.0, abs=1e-12)
    assert observation.height == pytest.approx(0.18)


def test_the_reward_reads_its_quantities_where_the_observation_puts_them():
    from drake_metaloco.blocks.observation import REWARD_INDICES

    rpy = RollPitchYaw(0.1, -0.2, 0.3)
    q_base = np.concatenate([rpy.ToQuaternion().wxyz(), [0.0, 0.0, 0.17]])
    yaw = 0.3
    v_base = np.concatenate([[0.0, 0.0, 0.0], [0.4 * math.cos(yaw), 0.4 * math.sin(yaw), 0.0]])
    state = observation_from_state(q_base, v_base, np.zeros(12), np.zeros(12))
    read = {name: state[getattr(REWARD_INDICES, name)] for name in ("roll", "pitch", "yaw")}
    assert read == pytest.approx({"roll": 0.1, "pitch": -0.2, "yaw": 0.3})
    assert state[REWARD_INDICES.forward_velocity] == pytest.approx(0.4)
    assert state[REWARD_INDICES.height] == pytest.approx(0.17)


def test_push_schedule_adds_overlapping_forces_in_time():
    pushes = BaseForceSchedule(
        BodyIndex(1),
        [PushConfig(1.0, 0.2, [0.0, 10.0, 0.0]), PushConfig(1.1, 1.0, [1.0, 0.0, 0.0])],
    )
    context = pushes.CreateDefaultContext()
    for time, expected in [
        (0.5, [0, 0, 0]),
        (1.05, [0, 10, 0]),
        (1.15, [1, 10, 0]),
        (1.5, [1, 0, 0]),
        (2.2, [0, 0, 0]),
    ]:
        context.SetTime(time)
        (applied,) = pushes.get_output_port().Eval(context)
        assert applied.body_index == BodyIndex(1)
        assert applied.F_Bq_W.translational() == pytest.approx(expected)


def test_piecewise_linear_schedule_with_a_step():
    times, values = [0.0, 10.0, 10.0, 15.0], [0.8, 0.1, 0.5, 0.5]
    assert piecewise_linear(times, values, -1.0) == 0.8
    assert piecewise_linear(times, values, 5.0) == pytest.approx(0.45)
    assert piecewise_linear(times, values, 10.0) == 0.5
    assert piecewise_linear(times, values, 99.0) == 0.5


def test_velocity_command_random_draws_depend_on_the_seed_only():
    command = VelocityCommandSource(random_interval_s=2.0, random_low=-0.2, random_high=0.5)
    context = command.CreateDefaultContext()
    command.SetSeed(context, 3)
    first = [command.command_at(context, t) for t in (0.0, 1.9, 2.0, 4.5)]
    assert first[0] == first[1] != first[2]
    assert all(-0.2 <= value <= 0.5 for value in first)
    command.SetSeed(context, 3)
    assert [command.command_at(context, t) for t in (0.0, 1.9, 2.0, 4.5)] == first
    command.SetSeed(context, 4)
    assert command.command_at(context, 0.0) != first[0]


def test_velocity_command_ramp():
    command = VelocityCommandSource([0.0, 10.0], [0.5, -0.2])
    context = command.CreateDefaultContext()
    context.SetTime(5.0)
    assert command.get_output_port().Eval(context)[0] == pytest.approx(0.15)


def test_stand_controller_outputs_the_nominal_pose():
    controller = make_controller("stand")
    context = controller.CreateDefaultContext()
    assert controller.GetOutputPort("desired_joint_positions").Eval(context) == pytest.approx(
        robot.nominal_joint_positions()
    )


@pytest.mark.parametrize("name", ["random", "random_unconstrained"])
def test_random_controller_stays_in_the_action_box(name):
    controller = make_controller(name)
    simulator = Simulator(controller)
    context = simulator.get_mutable_context()
    controller.GetInputPort("observation").FixValue(context, np.zeros(34))
    controller.GetInputPort("commanded_forward_velocity").FixValue(context, [0.5])
    controller.SetSeed(context, 7)
    actions = []
    for step in range(60):
        simulator.AdvanceTo(step * 0.02 + 0.01)  # just after the update at step·0.02
        actions.append(controller.GetOutputPort("desired_joint_positions").Eval(context).copy())
    actions = np.array(actions)
    assert np.all(actions >= robot.action_lower_limits() - 1e-6)
    assert np.all(actions <= robot.action_upper_limits() + 1e-6)
    velocity = np.abs(np.diff(actions, axis=0)) / 0.02
    if name == "random":
        assert velocity.max() <= robot.VELOCITY_LIMIT + 1e-3
    else:
        assert velocity.max() > robot.VELOCITY_LIMIT  # the ablation is not smooth


def test_unknown_controller_names_the_choices():
    with pytest.raises(ControllerError, match="valid controllers: stand, random"):
        make_controller("walk")


def test_plant_gives_every_geometry_the_ground_friction():
    builder = DiagramBuilder()
    plant, scene_graph, _ = AddSpotMicro(builder, ground_friction=0.3)
    assert isinstance(plant, MultibodyPlant)
    inspector = scene_graph.model_inspector()
    from pydrake.geometry import Role

    frictions = {
        inspector.GetProximityProperties(g)
        .GetProperty("material", "coulomb_friction")
        .dynamic_friction()
        for g in inspector.GetAllGeometryIds(Role.kProximity)
    }
    assert frictions == {0.3}
