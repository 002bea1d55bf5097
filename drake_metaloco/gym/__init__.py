"""The scenarios as Gymnasium environments (the `[gym]` extra): `drake_metaloco/SpotMicro-v0`.

Importing this package registers the environment, so that

    import drake_metaloco.gym
    env = gymnasium.make("drake_metaloco/SpotMicro-v0", scenario="slippery")

works, and `gymnasium.make("drake_metaloco.gym:drake_metaloco/SpotMicro-v0", ...)` works
without the import (Gymnasium 1.x imports the module named before the colon; it has no
plugin entry points any more). `scenario` is a scenario name, a `Scenario` or YAML text.
"""

from __future__ import annotations

import gymnasium

ENV_ID = "drake_metaloco/SpotMicro-v0"
ENTRY_POINT = "drake_metaloco.gym.env:SpotMicroEnv"


def register_envs() -> None:
    """Registers `ENV_ID` with Gymnasium, once."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT)


register_envs()


def __getattr__(name: str) -> object:
    # The environment imports pydrake; only registration happens on import.
    if name in ("SpotMicroEnv", "ActionController", "joint_targets", "normalised_action"):
        from drake_metaloco.gym import env

        return getattr(env, name)
    raise AttributeError(name)
