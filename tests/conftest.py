import os

import pytest
import torch

os.environ.setdefault("DRAKE_METALOCO_TEST", "1")
torch.set_num_threads(1)


@pytest.fixture
def build():
    """Builds a scenario diagram: build(scenario_name, controller, text=None)."""
    from drake_metaloco.blocks.controllers import make_controller
    from drake_metaloco.diagram import MakeScenarioDiagram
    from drake_metaloco.episode import EpisodeRunner
    from drake_metaloco.scenario import load_scenario

    def _build(name="default", controller="stand", text=None, meshcat=None):
        scenario = load_scenario(name, text=text)
        systems = MakeScenarioDiagram(scenario, make_controller(controller), meshcat=meshcat)
        return EpisodeRunner(systems)

    return _build
