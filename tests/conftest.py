import os
import shutil

import pytest
import torch

os.environ.setdefault("DRAKE_METALOCO_TEST", "1")
torch.set_num_threads(1)

#: The system tools tests run, by the Debian package that installs them.
SYSTEM_TOOLS = {"graphviz": ("dot",), "chromium": ("chromium", "chromium-browser")}


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "needs_tool(package): runs a system tool (SYSTEM_TOOLS in tests/conftest.py); "
        "skipped where it is missing, failed under CI=true",
    )


def pytest_runtest_setup(item):
    # One place for every test that needs a system tool: a fresh machine skips them with
    # the package to install; CI, which installs them all, must never skip one.
    for marker in item.iter_markers("needs_tool"):
        (package,) = marker.args
        if any(shutil.which(name) for name in SYSTEM_TOOLS[package]):
            continue
        message = f"needs `{SYSTEM_TOOLS[package][0]}`: apt-get install -y {package}"
        if os.environ.get("CI", "").lower() in ("true", "1"):
            pytest.fail(f"CI=true and {message}", pytrace=False)
        pytest.skip(message)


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
