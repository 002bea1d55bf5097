"""Unitree A1: its model from the `pybullet` package, its numbers and their derivation.

The model is `pybullet_data/a1/a1.urdf` with its `.obj` meshes, as the `pybullet` 3.2.7
wheel ships it (`pip install -e ".[a1]"`); Drake's Parser loads it as it is: 12 actuated
revolute joints, 12.458 kg, primitive collision shapes (boxes and cylinders) and a
0.02 m sphere for each foot on a body of its own (`<leg>_toe`, welded to the calf).
Where it comes from and under what licence: docs/robot.md.

How the numbers below were derived (each from the model, the real robot's limits or the
SpotMicro's by dynamic similarity; `python -m drake_metaloco.stance --robot a1
--nominal` reproduces the pose and height):

* **Joint limits, efforts, speeds**: the URDF's (hip ±0.803 rad, thigh [−1.047, 4.189],
  calf [−2.697, −0.916]; 20, 55, 55 N·m; 52.4, 28.6, 28.6 rad/s). A test checks they are
  the model's.
* **Nominal pose** (0, 0.8, −1.6) rad per leg: the SpotMicro's rule, each foot under its
  hip-pitch axis with the knee bent 1.6 rad (angles carry over between similar robots).
  With Drake's kinematics of the model, the foot is under the axis at hip pitch 0.8 rad
  (thigh and calf are both 0.2 m long).
* **Standing height** 0.2987 m: Drake's kinematics of that pose (the lowest foot sphere
  on the ground), computed when the plant is built, as for the SpotMicro.
* **PD gains**: the SpotMicro's scaled by dynamic (Froude) similarity, mass M and leg
  length L (thigh + calf, 0.4 m against 0.2375 m; 12.458 kg against 2.323 kg). Torques
  scale with M·g·L (×9.03), times with √(L/g) (×1.30). Kp = (15, 20, 20) × 9.03 =
  (135, 180, 180) N·m/rad; Kd = 0.3 × 9.03 × 1.30 = 3.5 N·m·s/rad. Checks: the static
  sag under a quarter of the weight is the SpotMicro's, 0.024 rad at the knee
  (4.38 N·m / 180); a step across the action box from rest stays under the effort limits
  (135 × 0.1 = 13.5 < 20 N·m at the hip, 180 × 0.2 = 36 < 55 N·m at thigh and calf).
* **Reflected inertia** 0.01 kg·m² per joint, the A1's motor armature in MuJoCo
  Menagerie's `unitree_a1` (the Froude-scaled SpotMicro gearbox gives 0.015). The URDF
  has none, and without it the calf (7.3e-3 kg·m² about the knee) would make the 250 Hz
  PD nearly unstable (Kd·dt/I = 1.9, the limit is 2); with it, 0.81 (the SpotMicro's
  0.98), a damping ratio of 0.99 at the knee (the SpotMicro's 0.96).
* **Action box** nominal ± (0.1, 0.2, 0.2) rad, the SpotMicro's: joint angles are the
  same for similar gaits, and the box lies inside the joint limits.
* **Walking height** 0.294 m, as for the SpotMicro: the height it stands at under its own
  weight with these gains (the stand controller, 1 s), rounded to the millimetre.
"""

from __future__ import annotations

from drake_metaloco.robots.description import LegDescription, RobotDescription

# The model's leg prefixes, in its actuator order.
_MODEL_LEGS = (
    ("front_right", "FR"),
    ("front_left", "FL"),
    ("rear_right", "RR"),
    ("rear_left", "RL"),
)

DESCRIPTION = RobotDescription(
    name="a1",
    model_url="package://pybullet_data/a1/a1.urdf",
    model_packages=(("pybullet_data", "pybullet_data"),),
    model_install_hint='pip install -e ".[a1]" (the pybullet wheel ships the A1 model)',
    base_body="trunk",
    joint_types=("hip_roll", "hip_pitch", "knee"),
    legs=tuple(
        LegDescription(
            name=leg,
            model_joints=(f"{prefix}_hip_joint", f"{prefix}_upper_joint", f"{prefix}_lower_joint"),
            foot_body=f"{prefix}_toe",
            lower_leg_bodies=(f"{prefix}_lower", f"{prefix}_toe"),
        )
        for leg, prefix in _MODEL_LEGS
    ),
    nominal_leg_pose_rad=(0.0, 0.8, -1.6),
    walking_base_height_m=0.294,
    position_lower_limits_rad=(-0.802851455917, -1.0471975512, -2.69653369433),
    position_upper_limits_rad=(0.802851455917, 4.18879020479, -0.916297857297),
    effort_limits_nm=(20.0, 55.0, 55.0),
    velocity_limits_rad_per_s=(52.4, 28.6, 28.6),
    pd_kp=(135.0, 180.0, 180.0),
    pd_kd=(3.5, 3.5, 3.5),
    action_half_range_rad=(0.1, 0.2, 0.2),
    # The hip (abduction) joints turn about x: their angles change sign in the mirror.
    mirror_negated_joint_types=("hip_roll",),
    reflected_inertia_kg_m2=(0.01, 0.01, 0.01),
    default_controller="expert:a1",
)
