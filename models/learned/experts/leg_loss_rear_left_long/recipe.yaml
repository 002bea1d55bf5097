condition: leg_loss_rear_left
episodes: 200
random_episodes: 1
episode_duration_s: 10.0
seed: 31
epochs_per_episode: 5
batch_size: 256
learning_rate: 0.001
heldout_fraction: 0.1
mpc:
  planner: icem
  planner_options:
    population: 100
    iterations: 1
    horizon: 20
  reward_options:
    height_target: 0.175
  constrained: true
  control_period_s: 0.02
  max_velocity: 8.0
  max_acceleration: 80.0
  max_jerk: 8000.0
  action_half_range: null
  nominal_joint_positions: null
  stance_after_loss: [0.09132690309868689, 1.1952182261379523, -1.3, -0.15, 0.6000000000000002, -1.4638194918553502,
    -0.14999999999999908, 0.6000000000000016, -1.6000000014252531, 0.15, 1.2, -1.6405867828294534]
init_from: leg_loss_rear_left
init_data: true
three_leg_stance: after-loss
