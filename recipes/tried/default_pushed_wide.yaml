# Tried (2026-12-16, not shipped): python -m drake_metaloco.train --recipe recipes/tried/default_pushed_wide.yaml --out runs/default_pushed_wide
# The default expert fine-tuned on pushes (push_training) in a hip-roll box three times as wide
# (0.3 rad against 0.1): room to step out sideways after a push from the side.
# Result: stopped after 84 of 150 MPC episodes; survival per block of 10 MPC episodes (three
# random 8-16 N pushes each) 20 40 20 30 40 50 60 20 %, against 30 30 20 20 40 30 40 40 % for the
# 0.1 rad box (default_pushed) at the same episodes: the wider box did not survive more pushes.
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
