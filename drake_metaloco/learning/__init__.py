"""Model-based RL for the SpotMicro in plain torch and numpy; nothing here knows Drake.

- ``models``: the MLP forward model (``forward_model``), the meta-trained model with one
  latent per condition (``meta_model``) and their one file format (``file_format``);
- ``planning``: smooth, bounded action sequences (``sampling``, paper III-A2), coloured
  noise, the walking reward and fall test (``reward``), the random-shooting, CEM, MPPI
  (``planners``) and iCEM (``icem``) planners, and ``MpcConfig`` (``mpc_config``);
- ``meta``: Reptile with one latent per condition (``reptile``, Algorithm 3), its tasks
  and inner optimiser, and the online adaptation from the last K transitions
  (``adaptation``, Algorithm 4);
- ``control_rate``: the 50 Hz control period every block and the planner step on;
- ``dataset``: transitions stored per episode with a held-out split by episode;
- ``mirror``: the left-right mirror image of a transition.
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
