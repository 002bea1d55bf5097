# Named scenarios for `python -m drake_metaloco.simulate --scenario NAME`.
# Each entry is a drake_metaloco.scenario.Scenario; omitted fields take its defaults
# (10 s, SAP at 4 ms, friction 0.8, command 0.5 m/s, controller expert:default).

default:
  description: "Flat ground, friction 0.8, commanded forward velocity 0.5 m/s."

slippery:
  description: "Slippery ground, friction 0.2."
  friction: {times_s: [0.0], values: [0.2]}

friction_0.4:
  description: "Ground friction 0.4 (friction studies)."
  friction: {times_s: [0.0], values: [0.4]}

friction_0.6:
  description: "Ground friction 0.6 (friction studies)."
  friction: {times_s: [0.0], values: [0.6]}

lateral_force:
  description: "A constant 3.5 N lateral 'wind' on the base, to the left, all episode."
  pushes:
    - {start_s: 0.0, duration_s: .inf, force_N: [0.0, 3.5, 0.0]}

push:
  description: "Four lateral 10 N pushes of 0.2 s on the base, alternating sides."
  controller: "expert:default_pushed?hip_roll_out=0.15&hip_pitch_out=0.1"
  pushes:
    - {start_s: 2.0, duration_s: 0.2, force_N: [0.0, 10.0, 0.0]}
    - {start_s: 4.0, duration_s: 0.2, force_N: [0.0, -10.0, 0.0]}
    - {start_s: 6.0, duration_s: 0.2, force_N: [0.0, 10.0, 0.0]}
    - {start_s: 8.0, duration_s: 0.2, force_N: [0.0, -10.0, 0.0]}

push_training:
  description: "Three pushes of 8-16 N for 0.2 s, at random times (1-3, 4-6, 7-9 s) and in random horizontal directions, by seed: training the recovery from a push."
  pushes:
    - {duration_s: 0.2, force_N: [0.0, 12.0, 0.0], random_start_s: [1.0, 3.0], random_yaw_deg: [-180.0, 180.0], random_scale: [0.67, 1.33]}
    - {duration_s: 0.2, force_N: [0.0, 12.0, 0.0], random_start_s: [4.0, 6.0], random_yaw_deg: [-180.0, 180.0], random_scale: [0.67, 1.33]}
    - {duration_s: 0.2, force_N: [0.0, 12.0, 0.0], random_start_s: [7.0, 9.0], random_yaw_deg: [-180.0, 180.0], random_scale: [0.67, 1.33]}

damaged_motor:
  description: "Front-right hip-pitch motor blocked at 0.5 rad from the start."
  motor_faults:
    - {joint: front_right_hip_pitch, angle_rad: 0.5, start_s: 0.0}

blocked_front_left_hip_pitch_forward:
  description: "Front-left hip-pitch motor blocked 0.35 rad forward of the nominal pose (1.25 rad) from the start: a fault no shipped model was trained on."
  motor_faults:
    - {joint: front_left_hip_pitch, angle_rad: 1.25, start_s: 0.0}

blocked_front_right_knee_straight:
  description: "Front-right knee motor blocked 0.35 rad straighter than the nominal pose (-1.25 rad) from the start: a fault no shipped model was trained on."
  motor_faults:
    - {joint: front_right_knee, angle_rad: -1.25, start_s: 0.0}

blocked_rear_right_knee_bent:
  description: "Rear-right knee motor blocked 0.35 rad more bent than the nominal pose (-1.95 rad) from the start: a fault no shipped model was trained on."
  motor_faults:
    - {joint: rear_right_knee, angle_rad: -1.95, start_s: 0.0}

amputation:
  description: "Front-right lower leg missing from the start: walking on three legs."
  # The default expert falls within a second on three legs; this one was trained so.
  controller: "expert:amputation"
  amputations:
    - {leg: front_right, start_s: 0.0}

amputation_rear_left:
  description: "Rear-left lower leg missing from the start: the centre of mass starts outside the three feet."
  controller: "expert:amputation_rear_left"
  amputations:
    - {leg: rear_left, start_s: 0.0}

leg_loss_front_right:
  description: "The front-right lower leg lost at a random moment of the walk (1-7 s, by seed)."
  amputations:
    - {leg: front_right, random_start_s: [1.0, 7.0]}

leg_loss_rear_left:
  description: "The rear-left lower leg lost at a random moment of the walk (1-7 s, by seed)."
  amputations:
    - {leg: rear_left, random_start_s: [1.0, 7.0]}

leg_loss_rear_left_at_start:
  description: "The rear-left lower leg lost after the first two control steps (0.04 s): the meta controller's start, where its first steps are planned on four legs."
  amputations:
    - {leg: rear_left, start_s: 0.04}

decreasing_friction:
  description: "Friction decreasing linearly from 0.8 to 0.1 over 10 s."
  friction: {times_s: [0.0, 10.0], values: [0.8, 0.1]}

varying_velocity:
  description: "Commanded forward velocity going linearly from 0.5 to -0.2 m/s over 10 s."
  command: {times_s: [0.0, 10.0], values: [0.5, -0.2]}

random_velocity:
  description: "A new commanded forward velocity in [-0.2, 0.5] m/s every 2 s."
  command: {random_interval_s: 2.0, random_low: -0.2, random_high: 0.5}

sequence:
  description: "20 s: default, blocked front-right hip, slippery, lateral force; changes every 5 s."
  duration_s: 20.0
  motor_faults:
    - {joint: front_right_hip_pitch, angle_rad: 0.5, start_s: 5.0, end_s: 10.0}
  friction: {times_s: [0.0, 10.0, 10.0, 15.0, 15.0], values: [0.8, 0.8, 0.2, 0.2, 0.8]}
  pushes:
    - {start_s: 15.0, duration_s: 5.0, force_N: [0.0, 3.5, 0.0]}

all_at_once:
  description: "20 s of sudden events: default, a 12 N push from the left at 5 s, slippery ground (mu 0.2) from 10 s, the rear-left lower leg lost at 14 s."
  duration_s: 20.0
  pushes:
    - {start_s: 5.0, duration_s: 0.2, force_N: [0.0, -12.0, 0.0]}
  friction: {times_s: [0.0, 10.0, 10.0], values: [0.8, 0.8, 0.2]}
  amputations:
    - {leg: rear_left, start_s: 14.0}

a1:
  description: "The Unitree A1 on flat ground, friction 0.8, commanded forward velocity 0.5 m/s."
  robot: a1

a1_slippery:
  description: "The Unitree A1 on slippery ground, friction 0.2."
  robot: a1
  friction: {times_s: [0.0], values: [0.2]}

a1_damaged_motor:
  description: "The Unitree A1 with its front-right hip-pitch motor blocked at 0.5 rad from the start."
  robot: a1
  motor_faults:
    - {joint: front_right_hip_pitch, angle_rad: 0.5, start_s: 0.0}

a1_sequence:
  description: "The Unitree A1 for 20 s: default, blocked front-right hip, slippery, lateral force; changes every 5 s (the sequence scenario's events)."
  robot: a1
  duration_s: 20.0
  motor_faults:
    - {joint: front_right_hip_pitch, angle_rad: 0.5, start_s: 5.0, end_s: 10.0}
  friction: {times_s: [0.0, 10.0, 10.0, 15.0, 15.0], values: [0.8, 0.8, 0.2, 0.2, 0.8]}
  pushes:
    - {start_s: 15.0, duration_s: 5.0, force_N: [0.0, 3.5, 0.0]}
