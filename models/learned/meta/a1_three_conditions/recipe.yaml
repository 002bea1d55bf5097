experts: [a1, a1_slippery, a1_damaged_motor]
mirror: false
pooled: false
pooled_epochs: 60
reptile:
  outer_iterations: 5000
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
  joint_fit_steps: 10000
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
  switch_probability: null
  choose_condition: true
planner_options:
  iterations: 3
