# Tried (2026-12-16, not shipped): three_legs with the rear-left condition from an expert whose first two steps were on four legs
# Its rear-left expert: recipes/tried/rear_left_at_start.yaml (--out runs/expert_rear_left_at_start): 41 episodes in 2.9 min, last 10 MPC episodes 2.44 m, 2 falls.
# python -m drake_metaloco.meta_train --recipe recipes/tried/three_legs_rear_start.yaml --out runs/meta_three_legs_rear_start
# Result (not shipped): 868 s; from the start, study seeds 10000-10009: rear left 7 of 10 (shipped three_legs: 7), rear right 1 of 10 (shipped: 5).
experts: [default, amputation, runs/expert_rear_left_at_start]
mirror: true
pooled: false
pooled_epochs: 60
reptile:
  outer_iterations: 20000
  inner_steps: 10
  inner_optimizer: adam
  inner_learning_rate: 0.001
  latent_learning_rate: null
  inner_batch_size: 500
  meta_step: 0.3
  latent_dim: 10
  latent_init_std: 1.0
  interpolate_latents: false
  loss_units: condition
  condition_outputs: false
  joint_fit_steps: 40000
  joint_fit_learning_rate: 0.001
  latent_fit_steps: 0
  latent_fit_learning_rate: 0.01
  fit_learning_rate_decay: linear
  seed: 0
  log_every: 100
adaptation:
  window: 5
  inner_steps: 5
  learning_rate: 3.0e-05
  latent_learning_rate: null
  optimizer: adam
  adapt_weights: true
  adapt_latent: true
  temperature: 1.0
  default_condition: 0
  score_window: null
  switch_probability: 0.05
  choose_condition: true
planner_options:
  iterations: 1
  horizon: 20
