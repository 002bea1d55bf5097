"""Our planners beside mbrl-lib's optimisers, driving the same shipped forward model.

    pip install -e ".[bench]" && pip install --no-deps mbrl==0.2.0
    python benchmarks/mbrl_comparison.py [--expert default] [--seeds 3] [--threads 1]

mbrl 0.2.0 (the newest) pins hydra-core 1.0.3 and omegaconf 2.0, which do not import
on Python 3.11 (a dataclass with a mutable default); installed without its pins, beside
the `[bench]` extra's newer hydra-core/omegaconf, its optimisers import and run.

Every row plans with the same model, reward (the expert's), horizon and rows per step
in the MPC LeafSystem of a default-scenario episode: our iCEM and CEM sample inside the
velocity/acceleration/jerk limits and the joint box; mbrl-lib's `CEMOptimizer` and
`ICEMOptimizer` know only the joint box (their samples are clipped to it), so the desired
joint jerk RMS is reported beside the distance. Seeds are the episodes' (`--seed0` on).
"""

from __future__ import annotations

import dataclasses
import statistics

import numpy as np
import torch

from drake_metaloco.blocks.controllers.mpc import MpcController, load_expert, resolve_expert
from drake_metaloco.diagram import MakeScenarioDiagram
from drake_metaloco.episode import EpisodeRunner, episode_metrics
from drake_metaloco.learning.planning.mpc_config import MpcConfig
from drake_metaloco.learning.planning.planners import rollout_returns
from drake_metaloco.programs.cli import ProgramParser, thread_count
from drake_metaloco.scenario import load_scenario


class MbrlPlanner:
    """mbrl-lib's `TrajectoryOptimizer` behind our planner interface (`plan`, `generator`,
    `warm_start`, `model_evaluations_per_step`), on our planner's model, reward and box."""

    def __init__(self, ours, optimizer: str, population: int, iterations: int) -> None:
        import omegaconf
        from mbrl.planning.trajectory_opt import TrajectoryOptimizer

        self._ours = ours
        self.sampler = ours.sampler
        self.generator = ours.generator
        self.horizon = ours.horizon
        common = {
            "num_iterations": iterations,
            "elite_ratio": 0.1,
            "population_size": population,
            "alpha": 0.1,
            "device": "cpu",
            "lower_bound": "???",
            "upper_bound": "???",
        }
        if optimizer == "icem":
            target = "mbrl.planning.ICEMOptimizer"
            options = common | {
                "population_decay_factor": 1.25,
                "colored_noise_exponent": 2.0,
                "keep_elite_frac": 0.3,
            }
        else:
            target = "mbrl.planning.CEMOptimizer"
            options = common | {"clipped_normal": False}
        self._optimizer = TrajectoryOptimizer(
            omegaconf.OmegaConf.create({"_target_": target, **options}),
            self.sampler.lower.cpu().numpy(),
            self.sampler.upper.cpu().numpy(),
            planning_horizon=self.horizon,
        )
        self.model_evaluations_per_step = 0

    @property
    def warm_start(self):
        return self._optimizer.previous_solution.clone()

    @warm_start.setter
    def warm_start(self, value) -> None:
        if value is None:
            self._optimizer.reset()
        else:
            self._optimizer.previous_solution = value.clone()

    def plan(self, state, history, commanded_velocity, *, latent=None):
        torch.manual_seed(self.generator.initial_seed())  # mbrl-lib draws from torch's RNG
        state = torch.as_tensor(state, dtype=torch.float32)
        rows = []

        def objective(sequences: torch.Tensor) -> torch.Tensor:
            rows.append(sequences.shape[0] * sequences.shape[1])
            ours = self._ours
            return rollout_returns(
                ours.model,
                ours.reward,
                state,
                sequences.float(),
                commanded_velocity,
                ours.discount,
                stop_at_predicted_fall=ours.stop_at_predicted_fall,
            )

        with torch.inference_mode():
            best = self._optimizer.optimize(objective)
        self.model_evaluations_per_step = sum(rows)
        return torch.as_tensor(best[0], dtype=torch.float32)


class MbrlMpcController(MpcController):
    """The MPC LeafSystem with an mbrl-lib optimiser in place of our planner."""

    def __init__(self, model, config: MpcConfig, optimizer: str, population: int) -> None:
        self._mbrl = (optimizer, population, config.planner_options["iterations"])
        super().__init__(model, config)

    def _make_planner(self, center):
        ours = super()._make_planner(center)
        return MbrlPlanner(ours, *self._mbrl)


def episode(controller: MpcController, seed: int, duration_s: float) -> dict:
    runner = EpisodeRunner(MakeScenarioDiagram(load_scenario("default"), controller))
    log = runner.run(duration_s=duration_s, seed=seed)
    metrics = episode_metrics(log)
    return {
        "distance": metrics["distance_m"],
        "fell": metrics["fell"],
        "jerk": metrics["desired_joint_jerk_rms"],
        "step_ms": metrics["mpc_step_ms_median"],
        "rows": metrics["mpc_model_evaluations_per_step"],
    }


def main() -> None:
    parser = ProgramParser(prog="python benchmarks/mbrl_comparison.py", description=__doc__)
    parser.add_argument("--expert", default="default")
    parser.add_argument("--threads", type=thread_count, default=1)  # 1 .. cores
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--seed0", type=int, default=0)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--horizon", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    try:
        import mbrl.planning  # noqa: F401
    except ImportError as error:
        raise SystemExit(
            f"mbrl-lib is not installed ({error}): pip install -e '.[bench]' && "
            "pip install --no-deps mbrl==0.2.0"
        ) from None
    try:
        model, shipped = load_expert(resolve_expert(args.expert))
    except FileNotFoundError:
        parser.error(f"--expert: no expert {args.expert!r} (a shipped name or a folder)")
    options = {"population": args.population, "iterations": args.iterations}
    options["horizon"] = args.horizon
    print(
        f"expert {args.expert}, {args.threads} thread(s), population {args.population}, "
        f"{args.iterations} iterations, H {args.horizon}, {args.seeds} seeds of "
        f"{args.duration:g} s from {args.seed0}"
    )
    rows = [
        ("ours: icem", lambda: MpcController(model, _config(shipped, "icem", options))),
        ("ours: cem", lambda: MpcController(model, _config(shipped, "cem", options))),
        (
            "mbrl-lib: ICEMOptimizer",
            lambda: MbrlMpcController(
                model, _config(shipped, "icem", options), "icem", args.population
            ),
        ),
        (
            "mbrl-lib: CEMOptimizer",
            lambda: MbrlMpcController(
                model, _config(shipped, "cem", options), "cem", args.population
            ),
        ),
    ]
    print(
        f"{'planner':26s} {'rows/step':>9s} {'step ms':>8s} {'distance m':>12s} "
        f"{'falls':>6s} {'jerk RMS rad/s³':>16s}"
    )
    for label, make in rows:
        results = [
            episode(make(), seed, args.duration)
            for seed in range(args.seed0, args.seed0 + args.seeds)
        ]
        distances = [r["distance"] for r in results]
        print(
            f"{label:26s} {results[0]['rows']:9d} "
            f"{statistics.median(r['step_ms'] for r in results):8.1f} "
            f"{np.mean(distances):6.2f} ± {np.std(distances):4.2f} "
            f"{sum(r['fell'] for r in results):6d} "
            f"{statistics.median(r['jerk'] for r in results):16.3g}"
        )


def _config(shipped: MpcConfig, planner: str, options: dict) -> MpcConfig:
    return dataclasses.replace(shipped, planner=planner, planner_options=dict(options))


if __name__ == "__main__":
    main()
