"""The MPC settings know a robot only by the joint counts its caller gives (its
description's): the action box and its centres are checked against them."""

import pytest

from drake_metaloco.learning.planning.mpc_config import (
    DEFAULT_JOINTS_PER_LEG,
    DEFAULT_NUM_JOINTS,
    MpcConfig,
    joint_angles_or_none,
)


def test_by_default_the_counts_are_the_default_robot_s_and_are_not_settings():
    assert (DEFAULT_NUM_JOINTS, DEFAULT_JOINTS_PER_LEG) == (12, 3)
    config = MpcConfig.from_dict({"action_half_range": [0.1, 0.2, 0.2]})
    assert "num_joints" not in config.to_dict()  # a shipped file reads as it was written
    with pytest.raises(ValueError, match="needs 12 finite joint angles"):
        MpcConfig.from_dict({"nominal_joint_positions": [0.0] * 8})


def test_another_robot_s_counts_size_the_box_and_its_centres():
    counts = {"num_joints": 8, "joints_per_leg": 2}
    config = MpcConfig.from_dict(
        {"action_half_range": [0.1, 0.2], "nominal_joint_positions": [0.0] * 8}, **counts
    )
    assert config.action_half_range == (0.1, 0.2)
    assert config.nominal_joint_positions == (0.0,) * 8
    with pytest.raises(ValueError, match="action_half_range needs 2 positive numbers"):
        MpcConfig.from_dict({"action_half_range": [0.1, 0.2, 0.2]}, **counts)
    with pytest.raises(ValueError, match="stance_after_loss needs 8 finite joint angles"):
        MpcConfig.from_dict({"stance_after_loss": [0.0] * 12}, **counts)
    with pytest.raises(ValueError, match="needs 8 finite joint angles"):
        joint_angles_or_none([0.0] * 12, "a centre", 8)


@pytest.mark.parametrize("counts", [(0, 3), (12, 5), (12.0, 3)])
def test_impossible_counts_are_refused(counts):
    num_joints, joints_per_leg = counts
    with pytest.raises(ValueError, match="joint counts must be positive, whole legs' worth"):
        MpcConfig.from_dict({}, num_joints=num_joints, joints_per_leg=joints_per_leg)
