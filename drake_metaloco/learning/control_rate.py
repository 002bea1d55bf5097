"""The control loop's rate (paper IV): one action every 1/50 s. The planner's steps, the
dataset's transitions, the controllers' and perturbations' events and the episode's
stepping are all on this grid."""

#: Seconds between two actions.
CONTROL_PERIOD_S = 0.02
