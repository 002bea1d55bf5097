"""The perturbations' settings: every impossible one is refused by name, the edges of the
valid ranges are accepted, and what is drawn by seed is drawn over the whole range."""

import math

import numpy as np
import pytest

from drake_metaloco.blocks.perturbations.amputation import AmputationConfig, random_loss_step
from drake_metaloco.blocks.perturbations.friction import FrictionConfig
from drake_metaloco.blocks.perturbations.motor_fault import MotorFaultConfig
from drake_metaloco.blocks.perturbations.push import PushConfig
from drake_metaloco.blocks.schedule import ConfigError


@pytest.mark.parametrize(
    "config, message",
    [
        (FrictionConfig([0.0], [-0.1]), r"^friction must be non-negative, got \[-0.1\]$"),
        (FrictionConfig([0.0], [10.5]), r"^friction values must be finite and in \[0, 10\]"),
        (FrictionConfig([0.0, 1.0], [0.8]), "^friction: times_s and values must be non-empty"),
        (
            MotorFaultConfig(joint="front_right_elbow"),
            "^unknown joint 'front_right_elbow'; valid joints: front_left_hip_roll, ",
        ),
        (
            MotorFaultConfig(joint="front_right_knee", angle_rad=0.2),
            r"^blocked angle of front_right_knee must be finite and in \[-2.59, 0.1\], got 0.2$",
        ),
        (
            MotorFaultConfig(start_s=-1.0),
            "^motor fault of front_right_hip_pitch: start_s must be finite",
        ),
        (
            MotorFaultConfig(start_s=1.0, end_s=1.0),
            "^motor fault of front_right_hip_pitch: end_s must be after start_s$",
        ),
        (
            AmputationConfig(leg="front_middle"),
            "^unknown leg 'front_middle'; valid legs: front_left, front_right, rear_left, "
            "rear_right$",
        ),
        (AmputationConfig(start_s=math.nan), "^amputation start_s must be finite"),
        (
            AmputationConfig(random_start_s=[1.0]),
            r"^amputation random_start_s: need \[low, high\], got 1 values$",
        ),
        (
            AmputationConfig(random_start_s=[-1.0, 1.0]),
            "^amputation random_start_s must be finite",
        ),
        (
            AmputationConfig(random_start_s=[2.0, 1.0]),
            "^amputation random_start_s: need low <= high$",
        ),
        (
            PushConfig(force_N=[1.0, 2.0]),
            r"^push force_N must have 3 components, got \[1.0, 2.0\]$",
        ),
        (PushConfig(duration_s=0.0), "^push duration_s must be positive, got 0.0$"),
        (PushConfig(duration_s=math.nan), "^push duration_s must be finite"),
        (PushConfig(start_s=-0.1), "^push start_s must be finite"),
        (
            PushConfig(force_N=[0.0, 101.0, 0.0]),
            r"^push force_N must be finite and in \[-100, 100\]",
        ),
        (
            PushConfig(force_N=[80.0, 80.0, 0.0]),
            r"^push force_N \[80.0, 80.0, 0.0\] is over 100 N in magnitude$",
        ),
        (
            PushConfig(force_N=[0.0, 60.0, 0.0], random_scale=[1.0, 2.0]),
            r"^push force_N \[0.0, 60.0, 0.0\] times random_scale \[1.0, 2.0\] is over 100 N in "
            "magnitude$",
        ),
        (
            PushConfig(random_yaw_deg=[-190.0, 0.0]),
            r"^push random_yaw_deg must be finite and in \[-180, 180\]",
        ),
        (
            PushConfig(random_start_s=[1.0, 2.0, 3.0]),
            r"^push random_start_s: need \[low, high\], got 3 values$",
        ),
        (
            PushConfig(random_scale=[2.0, 1.0]),
            r"^push random_scale: need low <= high, got \[2.0, 1.0\]$",
        ),
    ],
)
def test_an_impossible_perturbation_is_refused_by_name(config, message):
    with pytest.raises(ConfigError, match=message):
        config.validate()


@pytest.mark.parametrize(
    "config",
    [
        FrictionConfig([0.0, 1.0, 1.0], [0.0, 10.0, 0.8]),
        MotorFaultConfig(joint="front_right_knee", angle_rad=0.1, start_s=0.0, end_s=0.02),
        MotorFaultConfig(joint="front_right_knee", angle_rad=-2.59),
        AmputationConfig(leg="rear_right", start_s=3600.0, random_start_s=[1.0, 1.0]),
        PushConfig(duration_s=math.inf, force_N=[60.0, 80.0, 0.0]),  # 100 N exactly
        PushConfig(force_N=[0.0, 50.0, 0.0], random_scale=[0.0, 2.0]),
        PushConfig(random_yaw_deg=[-180.0, 180.0], random_start_s=[0.0, 3600.0]),
        PushConfig(random_start_s=[1.0, 1.0], random_yaw_deg=[30.0, 30.0], random_scale=[1.0, 1.0]),
        MotorFaultConfig(),
    ],
    ids=repr,
)
def test_the_edges_of_the_valid_ranges_are_accepted(config):
    config.validate()


def test_a_drawn_push_is_the_force_turned_about_the_vertical_and_scaled():
    config = PushConfig(
        force_N=[10.0, 5.0, 3.0],
        random_yaw_deg=[30.0, 30.0],
        random_scale=[2.0, 2.0],
        random_start_s=[1.0, 1.0],
    )
    start_s, force = config.drawn(np.random.default_rng(0))
    assert start_s == pytest.approx(1.0)
    turned = math.atan2(force[1], force[0]) - math.atan2(5.0, 10.0)
    assert math.degrees(turned) == pytest.approx(30.0)
    assert math.hypot(force[0], force[1]) == pytest.approx(2.0 * math.hypot(10.0, 5.0))
    assert force[2] == pytest.approx(6.0)
    # What is not drawn is the config's own: its start, its direction, its size.
    fixed = PushConfig(start_s=0.7, force_N=[10.0, 5.0, 3.0])
    start_s, force = fixed.drawn(np.random.default_rng(0))
    assert start_s == 0.7 and force == pytest.approx([10.0, 5.0, 3.0])
    turned_only = PushConfig(start_s=0.7, force_N=[10.0, 5.0, 3.0], random_yaw_deg=[90.0, 90.0])
    start_s, force = turned_only.drawn(np.random.default_rng(0))
    assert start_s == 0.7 and force == pytest.approx([-5.0, 10.0, 3.0])


def test_random_push_starts_are_on_the_50_hz_grid_and_reach_both_ends():
    config = PushConfig(random_start_s=[1.0, 1.04])
    rng = np.random.default_rng(0)
    starts = {round(config.drawn(rng)[0], 9) for _ in range(100)}
    assert starts == {1.0, 1.02, 1.04}


def test_random_loss_steps_reach_both_ends_and_repeat_by_seed():
    steps = {random_loss_step([1.0, 1.02], seed) for seed in range(40)}
    assert steps == {50, 51}
    assert [random_loss_step([0.2, 0.8], seed) for seed in range(5)] == [
        random_loss_step([0.2, 0.8], seed) for seed in range(5)
    ]
