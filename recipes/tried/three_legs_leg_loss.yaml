# Tried, not shipped: python -m drake_metaloco.meta_train --recipe recipes/tried/three_legs_leg_loss.yaml --out runs/meta_three_legs_loss
# three_legs' recipe on the experts told of a mid-walk loss (their data from the loss on).
# --study leg_loss with it: 8 of 40 losses survived (front right 30 %, front left 0 %,
# rear left 30 %, rear right 20 %; four legs 3.26 m), against 9 of 40 for the shipped
# three_legs; see the README's three-legs section.
experts: [default, leg_loss_front_right, leg_loss_rear_left]
mirror: true
reptile:
  outer_iterations: 20000
  inner_steps: 10
  inner_optimizer: adam
  inner_learning_rate: 0.001
  meta_step: 0.3
  latent_dim: 10
  loss_units: condition
  joint_fit_steps: 40000
  joint_fit_learning_rate: 0.001
  fit_learning_rate_decay: linear
  seed: 0
adaptation:
  learning_rate: 3.0e-05
  switch_probability: 0.05
planner_options: {iterations: 3}
