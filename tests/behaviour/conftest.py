"""Shared by the behaviour tests: one short episode of a shipped controller and its metrics.

These tests run the shipped models on short episodes (1-3 s) and assert what a user
relies on: the robot walks where it is told, a fall is a fall, adaptation reaches the
planner. `test_mutants.py` breaks each of these on purpose and checks a test here fails.
"""

import pytest

from drake_metaloco.episode import episode_metrics


@pytest.fixture
def episode(build):
    """episode(scenario, controller, text=None, duration_s=2.0, seed=0, stop_on_fall=True)
    -> (log, metrics) of one episode, the diagram built by the `build` fixture."""

    def run(
        scenario="default",
        controller="stand",
        text=None,
        *,
        duration_s=2.0,
        seed=0,
        stop_on_fall=True,
        step_callback=None,
    ):
        log = build(scenario, controller, text=text).run(
            duration_s=duration_s, seed=seed, stop_on_fall=stop_on_fall, step_callback=step_callback
        )
        return log, episode_metrics(log)

    return run
