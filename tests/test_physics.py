"""Physical facts the perturbations must produce."""

import numpy as np
import pytest
from pydrake.geometry import Role

from drake_metaloco import robot
from drake_metaloco.blocks.observation import ROLL
from drake_metaloco.blocks.perturbations.friction import friction_in_force

MASS_G = robot.total_mass() * 9.81


def lateral_push(force_n: float, duration_s: float = 1.0, start_s: float = 0.2) -> str:
    return (
        f"pushes: [{{start_s: {start_s}, duration_s: {duration_s}, "
        f"force_N: [0.0, {force_n}, 0.0]}}]"
    )


def lateral_drift(build, text: str, duration_s: float = 1.5) -> float:
    log = build("default", "stand", text=text).run(duration_s=duration_s)
    assert not log.fell
    return log.base_positions[-1, 1] - log.base_positions[0, 1]


def test_lateral_force_moves_the_base_sideways_and_more_force_moves_it_more(build):
    friction = "friction: {values: [0.2]}\n"
    drifts = [lateral_drift(build, friction + lateral_push(f)) for f in (0.0, 5.0, 7.0)]
    assert abs(drifts[0]) < 1e-3
    assert 0.01 < drifts[1] < drifts[2]


def test_push_above_mu_m_g_slides_on_slippery_ground_but_not_on_default(build):
    force = 1.3 * 0.2 * MASS_G  # above μ·m·g at μ = 0.2, far below it at μ = 0.8
    slippery = lateral_drift(build, "friction: {values: [0.2]}\n" + lateral_push(force))
    default = lateral_drift(build, "friction: {values: [0.8]}\n" + lateral_push(force))
    assert slippery > 0.05
    assert abs(default) < 0.01


def test_friction_0_2_slides_sooner_than_0_8(build):
    push = lateral_push(0.5 * 0.8 * MASS_G, duration_s=0.6)
    drifts = {
        mu: lateral_drift(build, f"friction: {{values: [{mu}]}}\n" + push) for mu in (0.2, 0.8)
    }
    assert drifts[0.2] > 5 * max(abs(drifts[0.8]), 1e-3)


def test_impulse_push_moves_the_robot_and_it_recovers_standing(build):
    log = build("push", "stand").run(duration_s=3.0)
    assert not log.fell
    lateral_velocity = log.observations[:, 31]
    push_window = (log.times_s >= 2.0) & (log.times_s <= 2.3)
    assert np.max(np.abs(lateral_velocity[push_window])) > 0.1


def test_a_15_n_side_push_tips_the_nominal_stance_over_but_not_a_spread_one():
    """The reason the pushed expert walks in a spread stance: 15 N for 0.2 s (1.3 m/s
    sideways) tips the robot standing on its nominal pose over, and not with its hip rolls
    turned 0.15 rad outward (2.4 cm more on each side)."""
    from drake_metaloco.blocks.controllers.simple import StandController
    from drake_metaloco.diagram import MakeScenarioDiagram
    from drake_metaloco.episode import EpisodeRunner
    from drake_metaloco.robots import robot_description
    from drake_metaloco.scenario import load_scenario

    spotmicro = robot_description("spotmicro")
    push = "pushes: [{start_s: 0.5, duration_s: 0.2, force_N: [0.0, 15.0, 0.0]}]"

    def largest_roll(pose) -> float:
        systems = MakeScenarioDiagram(
            load_scenario("default", text=push), StandController(nominal_joint_positions=pose)
        )
        log = EpisodeRunner(systems).run(duration_s=1.5, stop_on_fall=False)
        return float(np.max(np.abs(log.observations[:, ROLL])))

    assert largest_roll(spotmicro.nominal_joint_positions()) > np.pi / 2  # on its side
    assert largest_roll(spotmicro.spread_stance(0.15, 0.0)) < 0.15


def test_scheduled_friction_is_the_friction_in_force(build):
    runner = build("decreasing_friction", "stand")
    seen = {}

    def record(step, root_context):
        if step in (0, 250, 499):
            seen[step] = friction_in_force(runner.systems.scene_graph, root_context)

    runner.run(duration_s=10.0, step_callback=record)
    for step, expected in [(0, 0.8), (250, 0.45), (499, 0.8 - 0.7 * 499 / 500)]:
        assert seen[step] == pytest.approx([expected] * len(seen[step]))


def test_blocked_joint_holds_its_angle_while_commanded_elsewhere(build):
    runner = build("damaged_motor", "random")
    log = runner.run(duration_s=1.0, seed=3)
    index = robot.JOINT_NAMES.index("front_right_hip_pitch")
    commanded = log.actions[:, index]
    assert np.ptp(commanded) > 0.05  # the controller keeps commanding it
    assert log.observations[:, index] == pytest.approx(0.5, abs=1e-9)
    free = robot.JOINT_NAMES.index("front_left_hip_pitch")
    assert np.ptp(log.observations[:, free]) > 0.02


def test_motor_fault_ends_at_its_end_time(build):
    text = "motor_faults: [{joint: rear_left_knee, angle_rad: -1.4, start_s: 0.2, end_s: 0.6}]"
    log = build("default", "random", text=text).run(duration_s=1.2, seed=1)
    index = robot.JOINT_NAMES.index("rear_left_knee")
    q = log.observations[:, index]
    locked = (log.times_s >= 0.2) & (log.times_s < 0.6)
    assert q[locked] == pytest.approx(-1.4, abs=1e-9)
    assert np.ptp(q[log.times_s >= 0.7]) > 0.005


def test_amputated_lower_leg_no_longer_touches_the_ground(build):
    runner = build("amputation", "stand")
    systems = runner.systems
    contacts = {}

    def record(step, root_context):
        plant_context = systems.plant.GetMyContextFromRoot(root_context)
        results = systems.plant.get_contact_results_output_port().Eval(plant_context)
        inspector = systems.scene_graph.model_inspector()
        touching = set()
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            for body_index in (info.bodyA_index(), info.bodyB_index()):
                touching.add(systems.plant.get_body(body_index).name())
        contacts[step] = touching
        del inspector

    log = runner.run(duration_s=1.5, step_callback=record)
    lower_leg = robot.lower_leg_body_name("front_right")
    assert all(lower_leg not in touching for touching in contacts.values())
    assert "front_left_lower_leg" in contacts[len(contacts) - 1]
    # The state and action sizes are those of the whole robot.
    assert log.observations.shape[1] == 34 and log.actions.shape[1] == 12
    # Three legs carry the robot: it leans towards the missing one.
    assert log.observations[-1, 33] < robot.standing_base_height()


def test_amputation_at_a_later_time_keeps_the_foot_until_then(build):
    runner = build("default", "stand", text="amputations: [{leg: rear_left, start_s: 0.5}]")
    systems = runner.systems
    roles = []

    def record(step, root_context):
        sg_context = systems.scene_graph.GetMyContextFromRoot(root_context)
        inspector = systems.scene_graph.get_query_output_port().Eval(sg_context).inspector()
        frame = systems.plant.GetBodyFrameIdOrThrow(
            systems.plant.GetBodyByName("rear_left_lower_leg").index()
        )
        roles.append(inspector.NumGeometriesForFrameWithRole(frame, Role.kProximity))

    runner.run(duration_s=1.0, step_callback=record)
    assert roles[:25] == [1] * 25 and roles[25:] == [0] * (len(roles) - 25)


def test_a_random_loss_time_is_drawn_by_seed_on_one_reused_diagram(build):
    text = "amputations: [{leg: front_left, random_start_s: [0.2, 0.8]}]"
    runner = build("default", "stand", text=text)
    systems = runner.systems
    frame = systems.plant.GetBodyFrameIdOrThrow(
        systems.plant.GetBodyByName("front_left_lower_leg").index()
    )

    def loss_time(seed: int) -> float:
        times = []

        def record(step, root_context):
            sg_context = systems.scene_graph.GetMyContextFromRoot(root_context)
            inspector = systems.scene_graph.get_query_output_port().Eval(sg_context).inspector()
            if inspector.NumGeometriesForFrameWithRole(frame, Role.kProximity) == 0:
                times.append(root_context.get_time())

        runner.run(duration_s=1.0, seed=seed, step_callback=record)
        return times[0]

    first = [loss_time(seed) for seed in range(6)]
    assert all(0.2 - 1e-9 <= t <= 0.8 + 0.02 + 1e-9 for t in first)
    assert len({round(t, 6) for t in first}) > 2  # seeds differ
    assert [loss_time(seed) for seed in range(3)] == first[:3]  # one seed, one time


def test_a_reused_diagram_resets_every_perturbation(build):
    runner = build("damaged_motor", "random")
    first = runner.run(duration_s=0.5, seed=2)
    second = runner.run(duration_s=0.5, seed=2)
    assert np.array_equal(first.observations, second.observations)


def test_diverging_physics_ends_the_episode_at_the_last_sound_state():
    import numpy as np

    from drake_metaloco.blocks.controllers.base import JointTargetController
    from drake_metaloco.diagram import MakeScenarioDiagram
    from drake_metaloco.episode import EpisodeRunner, episode_metrics
    from drake_metaloco.scenario import load_scenario

    class Exploding(JointTargetController):
        """Sends NaN joint targets from 0.1 s on: the PD's torques, then the state, blow up."""

        def NextAction(self, context, history, state):
            targets = history[-1].copy()
            if context.get_time() >= 0.1:
                targets[:] = np.nan
            return targets

    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), Exploding()))
    log = runner.run(duration_s=1.0, stop_on_fall=False)
    assert log.diverged and 0.1 < log.diverged_at_s <= 0.2
    assert np.all(np.isfinite(log.observations)) and np.all(np.isfinite(log.base_positions))
    assert len(log.observations) == len(log.actions) + 1 == len(log.commands) + 1
    metrics = episode_metrics(log)
    assert metrics["diverged"] is True and np.isfinite(metrics["distance_m"])


def test_a_controller_fault_is_raised_as_what_it_is_not_read_as_divergence():
    import numpy as np
    import pytest

    from drake_metaloco.blocks.controllers.base import JointTargetController
    from drake_metaloco.diagram import MakeScenarioDiagram
    from drake_metaloco.episode import EpisodeRunner
    from drake_metaloco.scenario import load_scenario

    class OutOfMemory(JointTargetController):
        """Fails at 0.1 s as a torch allocation on a full machine does."""

        def NextAction(self, context, history, state):
            if context.get_time() >= 0.1:
                raise RuntimeError("DefaultCPUAllocator: can't allocate memory: you tried to")
            return history[-1].copy()

    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), OutOfMemory()))
    with pytest.raises(RuntimeError, match="allocate memory"):
        runner.run(duration_s=1.0)
    assert np.isfinite(runner.simulator.get_context().get_time())
