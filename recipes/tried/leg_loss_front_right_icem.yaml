# Tried (2026-12-16, not shipped): expert:leg_loss_front_right continued 80 MPC episodes on iCEM 100 x 1 x H 20.
# python -m drake_metaloco.train --recipe recipes/tried/leg_loss_front_right_icem.yaml --out runs/expert_leg_loss_front_right_icem
# Result: last 10 MPC episodes: distance 3.00 m, 1 falls (CEM original: see its MODEL.md)
condition: leg_loss_front_right
episodes: 80
random_episodes: 1
episode_duration_s: 10.0
seed: 7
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
  stance_after_loss: null
init_from: leg_loss_front_right
init_data: true
three_leg_stance: after-loss
