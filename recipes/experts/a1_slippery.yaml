# python -m drake_metaloco.train --recipe recipes/experts/a1_slippery.yaml --out models/learned/experts/a1_slippery
# The A1 expert fine-tuned on slippery ground (friction 0.2): its weights and its data kept
# (init_from, init_data), one random episode, 30 MPC episodes; a1.yaml's planner and reward.
condition: a1_slippery
episodes: 30
random_episodes: 1
episode_duration_s: 10.0
seed: 1
epochs_per_episode: 15
batch_size: 256
learning_rate: 0.001
heldout_fraction: 0.1
mpc:
  planner: icem
  planner_options:
    population: 200
    iterations: 2
    horizon: 10
  reward_options:
    height_target: 0.294
  constrained: true
  control_period_s: 0.02
  max_velocity: 8.0
  max_acceleration: 80.0
  max_jerk: 8000.0
init_from: a1
init_data: true
