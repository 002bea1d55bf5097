"""The Gymnasium environment: the checker, seeding, and the episode `simulate` runs."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="the [gym] extra is not installed")

import torch  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

from drake_metaloco import robot  # noqa: E402
from drake_metaloco.blocks.controllers.base import JointTargetController  # noqa: E402
from drake_metaloco.blocks.observation import REWARD_INDICES  # noqa: E402
from drake_metaloco.diagram import MakeScenarioDiagram  # noqa: E402
from drake_metaloco.episode import EpisodeRunner, has_fallen  # noqa: E402
from drake_metaloco.gym import ENV_ID  # noqa: E402
from drake_metaloco.gym.env import SpotMicroEnv, joint_targets, normalised_action  # noqa: E402
from drake_metaloco.learning.planning.mpc_config import make_reward  # noqa: E402
from drake_metaloco.scenario import ScenarioError, load_scenario  # noqa: E402

#: What the checker may say of this env: its observation is unbounded (velocities are).
UNBOUNDED_OBSERVATION = "Box observation space m"


class _Playback(JointTargetController):
    """Plays fixed joint targets, one per 50 Hz step (the last one held after the end)."""

    def __init__(self, targets: np.ndarray) -> None:
        super().__init__()
        self._targets = targets

    def NextAction(self, context, history, state):
        return self._targets[min(self.step_index(context), len(self._targets) - 1)]


def _wobble_actions(steps: int) -> np.ndarray:
    """Normalised float32 actions: each joint swinging over most of its box."""
    t = np.arange(steps)[:, None] * 0.02
    phases = np.linspace(0.0, 2.0 * np.pi, robot.NUM_JOINTS, endpoint=False)
    return (0.8 * np.sin(7.0 * t + phases)).astype(np.float32)


def _step_through(env, actions, seed):
    observation, _ = env.reset(seed=seed)
    observations, rewards, infos = [observation], [], []
    for action in actions:
        observation, reward, terminated, truncated, info = env.step(action)
        observations.append(observation)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos


def test_the_gymnasium_checker_passes():
    env = gymnasium.make(ENV_ID, scenario="slippery")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    others = [str(w.message) for w in caught if UNBOUNDED_OBSERVATION not in str(w.message)]
    assert others == []


def test_make_takes_a_name_yaml_text_or_a_scenario():
    by_text = gymnasium.make(ENV_ID, scenario="{duration_s: 0.5, friction: {values: [0.3]}}")
    assert by_text.unwrapped.scenario.duration_s == 0.5
    assert by_text.unwrapped.scenario.friction.values == [0.3]
    scenario = load_scenario("damaged_motor")
    assert gymnasium.make(ENV_ID, scenario=scenario).unwrapped.scenario is scenario


def test_make_needs_no_import_with_the_module_in_the_id():
    """Gymnasium 1.x imports the module before the colon (it has no plugin entry points)."""
    code = (
        "import gymnasium\n"
        f"env = gymnasium.make('drake_metaloco.gym:{ENV_ID}', scenario='push')\n"
        "print(len(env.unwrapped.scenario.pushes))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    assert result.stdout.split()[-1] == str(len(load_scenario("push").pushes))


def test_a_bad_scenario_name_is_refused_naming_the_valid_ones():
    with pytest.raises(
        ScenarioError, match="unknown scenario 'slipery'; valid scenarios: .*slippery"
    ):
        gymnasium.make(ENV_ID, scenario="slipery")


@pytest.mark.parametrize("scenario", ["damaged_motor", "leg_loss_rear_left_at_start"])
def test_an_episode_stepped_by_the_env_is_the_runners_with_the_same_actions(scenario):
    """Perturbations at t = 0 (a blocked motor) and at a later boundary (a lost leg)."""
    env = SpotMicroEnv(scenario)
    actions = _wobble_actions(50)
    observations, rewards, infos = _step_through(env, actions, seed=4)
    lower, upper = env.unwrapped.systems.controller.lower, env.unwrapped.systems.controller.upper
    targets = joint_targets(actions, lower, upper)

    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario(scenario), _Playback(targets)))
    log = runner.run(duration_s=len(actions) * 0.02, seed=4)

    assert len(observations) == len(log.observations) > 10  # both end at a fall, if any
    assert np.array_equal(log.actions, targets[: len(log.actions)])
    assert np.max(np.abs(observations - log.observations)) < 1e-9
    positions = np.array([info["base_position"] for info in infos])
    assert np.max(np.abs(positions - log.base_positions[1:])) < 1e-9
    # The planner's reward (one source) of the states reached, at the commands given.
    reward = make_reward(env.mpc_config, REWARD_INDICES)
    expected = reward(torch.as_tensor(log.observations[1:]), torch.as_tensor(log.commands))
    assert np.allclose(rewards, expected.numpy(), rtol=0, atol=1e-12)


def test_the_action_box_is_the_mpcs_around_the_nominal_stance():
    env = SpotMicroEnv("default")
    lower, upper = robot.action_limits()
    assert np.array_equal(env.systems.controller.lower, lower)
    assert np.array_equal(env.systems.controller.upper, upper)
    assert np.allclose(joint_targets(np.zeros(12), lower, upper), robot.nominal_joint_positions())
    assert np.array_equal(joint_targets(np.full(12, 3.0), lower, upper), upper)  # clipped
    assert np.allclose(
        normalised_action(joint_targets(-np.ones(12), lower, upper), lower, upper), -1
    )


def test_reset_is_reproducible_by_seed_and_seeds_differ():
    """The commands and the moment a leg is lost are drawn by seed."""
    env = SpotMicroEnv(
        "command: {random_interval_s: 0.1, random_low: -0.2, random_high: 0.5}\n"
        "amputations: [{leg: front_right, random_start_s: [0.02, 0.28]}]"
    )
    actions = _wobble_actions(15)
    first, first_rewards, first_infos = _step_through(env, actions, seed=7)
    again, again_rewards, _ = _step_through(env, actions, seed=7)
    assert np.array_equal(first, again) and np.array_equal(first_rewards, again_rewards)
    other, _, other_infos = _step_through(SpotMicroEnv(env.scenario), actions, seed=2)
    commands = [info["commanded_forward_velocity"] for info in first_infos]
    assert commands != [info["commanded_forward_velocity"] for info in other_infos]
    assert not np.array_equal(first, other)
    # Without a seed, the episode seed comes from the env's generator, itself seeded.
    env.reset(seed=3)
    drawn = [env.reset()[1]["seed"] for _ in range(2)]
    env.reset(seed=3)
    assert drawn == [env.reset()[1]["seed"] for _ in range(2)] and drawn[0] != drawn[1]


def test_a_fall_terminates_the_episode_at_the_step_it_happens():
    push = "pushes: [{start_s: 0.1, duration_s: 0.4, force_N: [0.0, 20.0, 0.0]}]"
    env = SpotMicroEnv(push)
    observations, _, _ = _step_through(env, np.zeros((100, 12), np.float32), seed=0)
    fallen = [has_fallen(observation) for observation in observations]
    assert fallen[-1] and not any(fallen[:-1])
    assert len(observations) < 100


def test_the_scenarios_duration_truncates_the_episode():
    env = SpotMicroEnv("{duration_s: 0.1}")
    env.reset(seed=0)
    flags = [env.step(np.zeros(12, np.float32))[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]
    assert env.simulator.get_context().get_time() == pytest.approx(0.1, abs=1e-12)


def test_render_gives_an_rgb_frame_of_the_robot():
    env = SpotMicroEnv("default", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(12, np.float32))
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # not a blank image: sky, ground and robot


def test_render_publishes_the_episode_as_a_meshcat_replay():
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(port=0))
    env = SpotMicroEnv("amputation", render_mode="meshcat", meshcat=meshcat)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(12, np.float32))
    before = len(meshcat.StaticHtml())
    assert env.render() is None
    assert len(meshcat.StaticHtml()) > before  # the replay's animation is in the page now
