"""Model-based RL for the SpotMicro in plain torch and numpy; nothing here knows Drake.

- ``sampling``: smooth, bounded action sequences (paper III-A2);
- ``reward``: the per-step walking reward and fall test on predicted states;
- ``forward_model``: the MLP forward model with frozen z-score normalisation, its file
  format and its training;
- ``dataset``: transitions stored per episode with a held-out split by episode;
- ``planner``: batched roll-outs and the random-shooting, CEM and MPPI planners;
- ``agent``: MPC settings (``MpcConfig``) to a planner;
- ``reptile``: meta-training with one latent per condition (Algorithm 3);
- ``adaptation``: online meta-adaptation from the last K transitions (Algorithm 4).

The planner's speed against bare forward passes: ``benchmarks/planner_speed.py``.
"""

from drake_metaloco.learning.dataset import TransitionArrays, TransitionDataset
from drake_metaloco.learning.meta.adaptation import (
    AdaptationConfig,
    AdaptationResult,
    MetaAdapter,
    load_parameters_into,
    working_copy,
)
from drake_metaloco.learning.meta.reptile import ReptileConfig, meta_step_size, meta_train
from drake_metaloco.learning.models.forward_model import (
    FoldedForwardModel,
    ForwardModel,
    ForwardModelConfig,
    evaluate_forward_model,
    fit_forward_model,
)
from drake_metaloco.learning.models.meta_model import MetaModel
from drake_metaloco.learning.planning import PLANNERS, ICEMPlanner, make_planner
from drake_metaloco.learning.planning.mpc_config import MpcConfig, make_mpc_planner
from drake_metaloco.learning.planning.planners import (
    CrossEntropyPlanner,
    DynamicsModel,
    MPPIPlanner,
    Planner,
    RandomShootingPlanner,
    StepReward,
    rollout_returns,
)
from drake_metaloco.learning.planning.reward import (
    FALL_TILT,
    StateIndices,
    WalkingReward,
    fallen,
)
from drake_metaloco.learning.planning.sampling import ConstrainedActionSampler

__all__ = [
    "AdaptationConfig",
    "AdaptationResult",
    "MetaAdapter",
    "MetaModel",
    "MpcConfig",
    "ReptileConfig",
    "load_parameters_into",
    "make_mpc_planner",
    "meta_step_size",
    "meta_train",
    "working_copy",
    "FALL_TILT",
    "PLANNERS",
    "ConstrainedActionSampler",
    "CrossEntropyPlanner",
    "DynamicsModel",
    "FoldedForwardModel",
    "ForwardModel",
    "ForwardModelConfig",
    "ICEMPlanner",
    "MPPIPlanner",
    "Planner",
    "RandomShootingPlanner",
    "StateIndices",
    "StepReward",
    "TransitionArrays",
    "TransitionDataset",
    "WalkingReward",
    "evaluate_forward_model",
    "fallen",
    "fit_forward_model",
    "make_planner",
    "rollout_returns",
]
