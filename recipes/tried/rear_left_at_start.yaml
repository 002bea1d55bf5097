# Tried (2026-12-16, not shipped): the rear-left expert, its first two steps on four legs (planned in the four-legged box), for the three-legs meta-model
# python -m drake_metaloco.train --recipe recipes/tried/rear_left_at_start.yaml --out runs/expert_rear_left_at_start
# Result: 41 episodes in 2.9 min; last 10 MPC episodes 2.44 m, 2 falls.
condition: leg_loss_rear_left_at_start
episodes: 40
random_episodes: 1
episode_duration_s: 10.0
seed: 9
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
init_from: amputation_rear_left
init_data: true
three_leg_stance: after-loss
