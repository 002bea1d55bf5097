# python -m drake_metaloco.train --recipe recipes/experts/default_pushed_wide.yaml --out models/learned/experts/default_pushed_wide
# The default expert fine-tuned on pushes (push_training) in a hip-roll box three times as wide
# (0.3 rad against 0.1): room to step out sideways after a push from the side.
condition: push_training
episodes: 150
random_episodes: 1
episode_duration_s: 10.0
seed: 22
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
  action_half_range: [0.3, 0.2, 0.2]
  nominal_joint_positions: null
  stance_after_loss: null
init_from: default
init_data: true
