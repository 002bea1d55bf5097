# python -m drake_metaloco.train --recipe recipes/experts/leg_loss_front_right.yaml --out models/learned/experts/leg_loss_front_right
condition: leg_loss_front_right
episodes: 60
random_episodes: 1
episode_duration_s: 10.0
seed: 2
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
init_from: amputation
init_data: true
three_leg_stance: after-loss
