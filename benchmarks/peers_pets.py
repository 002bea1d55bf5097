"""PETS by mbrl-lib for benchmarks/peers.py: the library's probabilistic ensemble and CEM
agent learning the SpotMicro environment, step by step as mbrl-lib's `mbrl.algorithms.pets`
does, with our reward and fall test as its known reward and termination functions.

Install (mbrl 0.2.0, the newest, pins gymnasium 0.26.3, hydra-core 1.0.3 and omegaconf 2.0,
which do not install or import beside this project's gymnasium 1.4.0 on Python 3.11; the
library itself runs without its pins):

    pip install -e ".[peers]"
    pip install --no-deps mbrl==0.2.0

The `[peers]` extra brings omegaconf 2.3.0, hydra-core 1.3.2 (and its antlr4 4.9.3) and
termcolor, which mbrl imports. Hydra 1.3 instantiates nested configs by default and 1.0 did
not, so the configs below say `_recursive_: false` where mbrl expects a config, not an
object (the ensemble's activation, the agent's optimiser).

The pieces are mbrl-lib's, wired as its PETS example (`mbrl/algorithms/pets.py`,
`notebooks/pets_example.ipynb`): `mbrl.util.common.create_one_dim_tr_model` (a
`GaussianMLP` ensemble in a `OneDTransitionRewardModel`, inputs normalised, deltas as
targets), `create_replay_buffer`, `ModelTrainer` with `train_model_and_save_model_and_data`
every `freq_train_model` steps, `ModelEnv`, and
`mbrl.planning.create_trajectory_optim_agent_for_model` with its `CEMOptimizer`. The
first `initial_exploration_steps` transitions come from its `RandomAgent`, as in PETS;
every transition, random or planned, counts towards the budget.

Hyperparameters (`DEFAULTS`): mbrl-lib's PETS configuration for HalfCheetah
(`examples/conf`: `algorithm/pets.yaml`, `dynamics_model/gaussian_mlp_ensemble.yaml`,
`action_optimizer/cem.yaml`, `overrides/pets_halfcheetah.yaml`: the locomotion task whose
reward, like ours, is known and not learned), with the planner scaled down so that one
step plans in bounded time on one CPU thread: horizon 30 -> 10 (0.2 s at 50 Hz, our
MPC's horizon), population 400 -> 100, particles 20 -> 5 (one per elite member), CEM's
5 iterations kept: 25 000 model rows a step instead of 1 200 000. The first 500
transitions (one 10 s episode, as mbrl explores for one trial) are random.

Cost, measured on this project's 2-core Xeon machine with one torch thread while two or
three other runs shared its cores (so an idle core is faster): a planned step 0.40 s of
wall time (median; 0.24 s of CPU) on the trained ensemble, the library's own 1 200 000
rows 6.5 s; the environment step 7 ms; a model training (12 epochs) 7.7 ms per stored
transition. A run of 2 000 transitions took 229 s of training wall time to its first
1 000 (half of them random) and 275 s for the next 1 000; evaluating one 10 s episode
plans 500 steps (2-3 min).

Reward: the environment's own `walking_reward` (the planner's `make_reward`) of each
predicted next observation at the command of the last step, held over the horizon as our
MPC holds it; termination: `episode.has_fallen`'s test (roll or pitch past `FALL_TILT`),
batched (`learning.planning.reward.fallen`). `ModelEnv` gives no reward after a
predicted fall.
"""

from __future__ import annotations

import contextlib
import copy
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

#: mbrl-lib's PETS settings for HalfCheetah, as its example configuration files give them.
LIBRARY_DEFAULTS: dict[str, Any] = {
    # dynamics_model/gaussian_mlp_ensemble.yaml
    "ensemble_size": 7,
    "num_layers": 4,
    "hid_size": 200,
    "activation": "SiLU",
    "deterministic": False,
    "propagation_method": "random_model",
    "learn_logvar_bounds": False,
    # algorithm/pets.yaml
    "normalize": True,
    "normalize_double_precision": True,
    "target_is_delta": True,
    "num_particles": 20,
    "replan_freq": 1,
    "initial_exploration_steps": 1000,  # ${overrides.trial_length}
    # overrides/pets_halfcheetah.yaml
    "learned_rewards": False,
    "num_elites": 5,
    "model_lr": 0.00028,
    "model_wd": 0.0001,
    "model_batch_size": 32,
    "validation_ratio": 0.0,
    "freq_train_model": 1000,
    "patience": 12,
    "num_epochs_train_model": 12,
    "planning_horizon": 30,
    "cem_num_iters": 5,
    "cem_elite_ratio": 0.16,
    "cem_population_size": 400,
    "cem_alpha": 0.12,
    "cem_clipped_normal": False,
    # action_optimizer/cem.yaml
    "return_mean_elites": True,
}
#: What `pets` runs: the library's settings with the planner scaled to one CPU thread and
#: the first of our 10 s episodes random (the module docstring says why).
DEFAULTS: dict[str, Any] = LIBRARY_DEFAULTS | {
    "planning_horizon": 10,
    "cem_population_size": 100,
    "num_particles": 5,
    "initial_exploration_steps": 500,
}
#: Settings this module fixes: the reward is ours, not learned.
_FIXED = {"learned_rewards": False}


def settings(overrides: dict[str, Any] | None) -> dict[str, Any]:
    """`DEFAULTS` with `overrides`; ValueError naming unknown or fixed keys."""
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"pets has no hyperparameters {unknown}; valid: {sorted(DEFAULTS)}")
    fixed = sorted(key for key in overrides if key in _FIXED and overrides[key] != _FIXED[key])
    if fixed:
        raise ValueError(f"pets: {fixed} are fixed here ({_FIXED})")
    chosen = DEFAULTS | overrides
    rows = chosen["cem_population_size"] * chosen["num_particles"]
    if rows % chosen["num_elites"]:
        raise ValueError(
            "pets: cem_population_size x num_particles must be a multiple of num_elites "
            f"(mbrl's ensemble splits the batch among them), got {rows} and "
            f"{chosen['num_elites']}"
        )
    return chosen


def library_version() -> str:
    import mbrl

    return f"mbrl-lib {mbrl.__version__}"


def _configs(chosen: dict[str, Any], capacity: int):
    """mbrl's configuration objects, laid out as its `examples/conf` composes them."""
    import omegaconf

    cfg = omegaconf.OmegaConf.create(
        {
            "dynamics_model": {
                "_target_": "mbrl.models.GaussianMLP",
                "_recursive_": False,
                "device": "cpu",
                "num_layers": chosen["num_layers"],
                "in_size": "???",
                "out_size": "???",
                "ensemble_size": chosen["ensemble_size"],
                "hid_size": chosen["hid_size"],
                "deterministic": chosen["deterministic"],
                "propagation_method": chosen["propagation_method"],
                "learn_logvar_bounds": chosen["learn_logvar_bounds"],
                "activation_fn_cfg": {"_target_": f"torch.nn.{chosen['activation']}"},
            },
            "algorithm": {
                "learned_rewards": chosen["learned_rewards"],
                "target_is_delta": chosen["target_is_delta"],
                "normalize": chosen["normalize"],
                "normalize_double_precision": chosen["normalize_double_precision"],
                "dataset_size": capacity,
            },
            "overrides": {
                "num_steps": capacity,
                "num_elites": chosen["num_elites"],
                "model_batch_size": chosen["model_batch_size"],
                "validation_ratio": chosen["validation_ratio"],
                "patience": chosen["patience"],
                "num_epochs_train_model": chosen["num_epochs_train_model"],
            },
        }
    )
    agent_cfg = omegaconf.OmegaConf.create(
        {
            "_target_": "mbrl.planning.TrajectoryOptimizerAgent",
            "_recursive_": False,
            "action_lb": "???",
            "action_ub": "???",
            "planning_horizon": chosen["planning_horizon"],
            "replan_freq": chosen["replan_freq"],
            "verbose": False,
            "optimizer_cfg": {
                "_target_": "mbrl.planning.CEMOptimizer",
                "num_iterations": chosen["cem_num_iters"],
                "elite_ratio": chosen["cem_elite_ratio"],
                "population_size": chosen["cem_population_size"],
                "alpha": chosen["cem_alpha"],
                "lower_bound": "???",
                "upper_bound": "???",
                "return_mean_elites": chosen["return_mean_elites"],
                "device": "cpu",
                "clipped_normal": chosen["cem_clipped_normal"],
            },
        }
    )
    return cfg, agent_cfg


class Pets:
    """One PETS learner on `env` (a `drake_metaloco/SpotMicro-v0` environment), with the
    interface benchmarks/peers.py drives: `num_timesteps`, `learn`, `save`,
    `save_replay_buffer`, `load` and `evaluation_policy`.

    Args:
        env: the training environment; its `walking_reward` is the planner's reward.
        seed: seeds the ensemble's initialisation, the buffer's sampling, the random
            actions and the first training episode.
        hyperparameters: `settings(...)` of the run.
        capacity: the replay buffer's size (the run's largest budget).
    """

    MODEL_FILE = "model.pt"
    #: mbrl's `ReplayBuffer.save` writes this name into a folder.
    BUFFER_FILE = "replay_buffer.npz"

    def __init__(self, env, *, seed: int, hyperparameters: dict[str, Any], capacity: int) -> None:
        import mbrl.models
        import mbrl.planning
        import mbrl.util.common

        from drake_metaloco.blocks.observation import REWARD_INDICES
        from drake_metaloco.learning.planning.reward import fallen

        self.env, self.seed, self.hyperparameters = env, seed, hyperparameters
        self.num_timesteps = 0
        self.command = 0.0  # m/s: the command the planner rewards walking at
        self._walking_reward = env.unwrapped.walking_reward
        self._fallen = lambda states: fallen(states, REWARD_INDICES)
        obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
        torch.manual_seed(seed)  # the ensemble's initial weights
        self._cfg, self._agent_cfg = _configs(hyperparameters, capacity)
        self.dynamics_model = mbrl.util.common.create_one_dim_tr_model(
            self._cfg, obs_shape, act_shape
        )
        self.replay_buffer = self._make_buffer(np.random.default_rng(seed))
        self.model_env = mbrl.models.ModelEnv(
            env,
            self.dynamics_model,
            self._termination,
            self._reward,
            generator=torch.Generator().manual_seed(seed),
        )
        self.model_trainer = mbrl.models.ModelTrainer(
            self.dynamics_model,
            optim_lr=hyperparameters["model_lr"],
            weight_decay=hyperparameters["model_wd"],
        )
        self.agent = self._make_agent()
        self.random_agent = mbrl.planning.RandomAgent(env)
        env.action_space.seed(seed)
        self.trained = False
        self._observation: np.ndarray | None = None
        self._info: dict[str, Any] = {}
        self._episode_seed: int | None = seed

    # -- mbrl's reward and termination functions: (actions, next observations) -> (B, 1) --

    def _reward(self, actions: torch.Tensor, next_observations: torch.Tensor) -> torch.Tensor:
        return self._walking_reward(next_observations, self.command).unsqueeze(-1)

    def _termination(self, actions: torch.Tensor, next_observations: torch.Tensor) -> torch.Tensor:
        return self._fallen(next_observations).unsqueeze(-1)

    def _make_buffer(self, rng: np.random.Generator, load_dir: Path | None = None):
        import mbrl.util.common

        dtype = np.double if self.hyperparameters["normalize_double_precision"] else np.float32
        return mbrl.util.common.create_replay_buffer(
            self._cfg,
            self.env.observation_space.shape,
            self.env.action_space.shape,
            obs_type=dtype,
            action_type=dtype,
            reward_type=dtype,
            load_dir=load_dir,
            rng=rng,
        )

    def _make_agent(self):
        import mbrl.planning

        return mbrl.planning.create_trajectory_optim_agent_for_model(
            self.model_env,
            copy.deepcopy(self._agent_cfg),
            num_particles=self.hyperparameters["num_particles"],
        )

    # -- training ---------------------------------------------------------------------

    def train_model(self) -> None:
        """mbrl's model training on every transition so far (normaliser updated first);
        it also picks the `num_elites` best members."""
        import mbrl.util.common

        mbrl.util.common.train_model_and_save_model_and_data(
            self.dynamics_model, self.model_trainer, self._cfg.overrides, self.replay_buffer
        )
        self.trained = True

    def learn(self, total_timesteps: int, on_step: Callable[[int], None]) -> None:
        """`total_timesteps` environment transitions, as mbrl's PETS loop takes them;
        `on_step(num_timesteps)` after each. A transition the physics diverged in
        (``info["diverged"]``) ends its episode and is not learned from."""
        exploration = self.hyperparameters["initial_exploration_steps"]
        frequency = self.hyperparameters["freq_train_model"]
        end = self.num_timesteps + total_timesteps
        while self.num_timesteps < end:
            if self._observation is None:
                self._observation, self._info = self.env.reset(seed=self._episode_seed)
                self._episode_seed = None  # later episodes: the environment's generator
                self.agent.reset()
            planned = self.num_timesteps - exploration  # mbrl's env_steps after exploring
            if planned >= 0 and (planned % frequency == 0 or not self.trained):
                self.train_model()
            agent = self.random_agent if planned < 0 else self.agent
            self.command = float(self._info["commanded_forward_velocity"])
            action = agent.act(self._observation)
            next_observation, reward, terminated, truncated, info = self.env.step(action)
            if not info.get("diverged", False):
                self.replay_buffer.add(
                    self._observation, action, next_observation, reward, terminated, truncated
                )
            self.num_timesteps += 1
            if terminated or truncated:
                self._observation, self._info = None, {}
            else:
                self._observation, self._info = next_observation, info
            on_step(self.num_timesteps)

    # -- evaluation -------------------------------------------------------------------

    @contextlib.contextmanager
    def evaluation_policy(
        self,
    ) -> Iterator[tuple[Callable[[np.ndarray, dict], np.ndarray], Callable[[int], None]]]:
        """`(predict, start)` for `evaluate_policy`: a CEM agent of its own on the present
        ensemble, reset and seeded by `start(episode_seed)`; the training's torch random
        state is restored afterwards, so evaluating does not change the training."""
        if not self.trained:
            raise RuntimeError("pets: the model is evaluated before it was first trained")
        agent = self._make_agent()
        command_during_training = self.command

        def start(episode_seed: int) -> None:
            agent.reset()
            torch.manual_seed(episode_seed)

        def predict(observation: np.ndarray, info: dict) -> np.ndarray:
            self.command = float(info["commanded_forward_velocity"])
            return agent.act(observation)

        with torch.random.fork_rng(devices=[]):
            try:
                yield predict, start
            finally:
                self.command = command_during_training

    # -- the checkpoint -----------------------------------------------------------------

    def save(self, path: Path) -> None:
        """The ensemble's state dict and elites, the normaliser's statistics, the
        trainer's optimiser state and the step count, in one file."""
        model = self.dynamics_model.model
        normalizer = self.dynamics_model.input_normalizer
        torch.save(
            {
                "ensemble": model.state_dict(),
                # Plain values and tensors only: the file loads with weights_only=True.
                "elite_models": None
                if model.elite_models is None
                else [int(index) for index in model.elite_models],
                "normalizer": None
                if normalizer is None
                else {"mean": normalizer.mean, "std": normalizer.std},
                "optimizer": self.model_trainer.optimizer.state_dict(),
                "num_timesteps": self.num_timesteps,
                "trained": self.trained,
            },
            path,
        )

    def save_replay_buffer(self, path: Path) -> None:
        """mbrl's `ReplayBuffer.save` (it names the file), moved to `path`."""
        with tempfile.TemporaryDirectory(dir=Path(path).parent) as folder:
            self.replay_buffer.save(folder)
            (Path(folder) / self.BUFFER_FILE).replace(path)

    def load(self, model_file: Path, buffer_file: Path) -> None:
        """Continues from `save`'s and `save_replay_buffer`'s files (the buffer's named
        `BUFFER_FILE`, as mbrl's load wants); the run's next episode starts afresh (as
        SB3's do), and the random generators are seeded from (seed, steps)."""
        if Path(buffer_file).name != self.BUFFER_FILE:
            raise ValueError(f"mbrl loads a replay buffer named {self.BUFFER_FILE}: {buffer_file}")
        state = torch.load(model_file, weights_only=True)  # nothing in the file runs
        model = self.dynamics_model.model
        model.load_state_dict(state["ensemble"])
        if state["elite_models"] is not None:
            model.set_elite(state["elite_models"])
        if state["normalizer"] is not None:
            self.dynamics_model.input_normalizer.mean = state["normalizer"]["mean"]
            self.dynamics_model.input_normalizer.std = state["normalizer"]["std"]
        self.model_trainer.optimizer.load_state_dict(state["optimizer"])
        self.num_timesteps = int(state["num_timesteps"])
        self.trained = bool(state["trained"])
        entropy = np.random.SeedSequence([self.seed, self.num_timesteps])
        self.replay_buffer = self._make_buffer(
            np.random.default_rng(entropy), load_dir=Path(buffer_file).parent
        )
        self._episode_seed = int(entropy.generate_state(1)[0] % 2**31)
        torch.manual_seed(self._episode_seed)
