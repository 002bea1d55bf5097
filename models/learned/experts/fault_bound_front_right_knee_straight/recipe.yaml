condition: blocked_front_right_knee_straight
episodes: 150
random_episodes: 1
episode_duration_s: 10.0
seed: 41
epochs_per_episode: 5
batch_size: 256
learning_rate: 0.001
heldout_fraction: 0.1
mpc:
  planner: icem
  planner_options:
    population: 100
    iterations: 1
    horizon: 10
  reward_options:
    height_target: 0.175
  constrained: true
  control_period_s: 0.02
  max_velocity: 8.0
  max_acceleration: 80.0
  max_jerk: 8000.0
  action_half_range: null
  nominal_joint_positions: [0.0, 0.9, -1.6, 0.0, 0.9, -1.25, 0.0, 0.9, -1.6, 0.0, 0.9, -1.6]
  stance_after_loss: null
init_from: default
init_data: true
three_leg_stance: none
