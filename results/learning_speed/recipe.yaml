condition: default
episodes: 80
random_episodes: 20
episode_duration_s: 10.0
seed: 0
epochs_per_episode: 5
batch_size: 256
learning_rate: 0.001
heldout_fraction: 0.1
mpc:
  planner: cem
  planner_options:
    population: 250
    iterations: 4
    horizon: 10
  reward_options:
    height_target: 0.175
  constrained: true
  control_period_s: 0.02
  max_velocity: 8.0
  max_acceleration: 80.0
  max_jerk: 8000.0
  action_half_range: null
  nominal_joint_positions: null
  stance_after_loss: null
init_from: null
init_data: false
three_leg_stance: none
