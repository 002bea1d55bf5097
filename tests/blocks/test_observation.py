"""The observation block: its named layout and the values it computes."""

import math

import numpy as np
import pytest
from pydrake.math import RollPitchYaw

from drake_metaloco.blocks.observation import OBSERVATION_NAMES, Observation, observation_from_state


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
