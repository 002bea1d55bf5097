# python -m drake_metaloco.train --recipe recipes/experts/fault_bound_front_right_knee_straight.yaml --out models/learned/experts/fault_bound_front_right_knee_straight
# Run first with episodes: 40, then extended with --set episodes=150 (the same run, continued from its checkpoint).
# The upper bound of a fault no shipped model was trained on (issue 33, item 4): the default
# expert fine-tuned, with its data, in the fault's scenario, planning in the box pinned at
# the blocked angle (it is told of the fault), on the shipped iCEM 100 x 1 x H 10.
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
  nominal_joint_positions: [0.0, 0.9, -1.6, 0.0, 0.9, -1.25, 0.0, 0.9, -1.6, 0.0, 0.9, -1.6]
init_from: default
init_data: true
