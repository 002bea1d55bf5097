# python -m drake_metaloco.meta_train --recipe recipes/meta/three_legs_leg_loss.yaml --out models/learned/meta/three_legs
# three_legs' recipe with the three-legged conditions' data from experts that also lost
# their leg mid-walk (recipes/experts/leg_loss_*.yaml), so the conditions know recovery.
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
