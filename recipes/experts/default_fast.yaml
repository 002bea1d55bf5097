# python benchmarks/learning_speed.py --recipe recipes/experts/default_fast.yaml --seeds 0 1 2
# The default expert's recipe, changed to learn faster from scratch: 3 random episodes
# (not 20), the model fitted 15 epochs per episode (not 5: the first fits have a few
# hundred transitions, so 5 epochs are a handful of gradient steps), planned with iCEM
# 200 x 2 x H 10 (not CEM 250 x 4 x 10: 40 % of its model rows per step). Chosen on the
# training seed 7 (results/learning_speed/report.md, the tuning rows).
condition: default
episodes: 60
random_episodes: 3
episode_duration_s: 10.0
seed: 0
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
    height_target: 0.175
  constrained: true
  control_period_s: 0.02
  max_velocity: 8.0
  max_acceleration: 80.0
  max_jerk: 8000.0
init_from: null
init_data: false
