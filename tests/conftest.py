import importlib.util
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import torch

os.environ.setdefault("DRAKE_METALOCO_TEST", "1")
torch.set_num_threads(1)

#: The system tools tests run, by the Debian package that installs them.
SYSTEM_TOOLS = {"graphviz": ("dot",), "chromium": ("chromium", "chromium-browser")}
#: The Python packages that only some tests need, by the command that installs them.
OPTIONAL_PACKAGES = {
    "stable_baselines3": 'pip install -e ".[peers]"',
    # mbrl 0.2.0's pins do not fit Python 3.11 (benchmarks/peers_pets.py), so no extra has it.
    "mbrl": "pip install --no-deps mbrl==0.2.0",
}


ROOT = Path(__file__).resolve().parents[1]
#: What running the code leaves that no one reads back: caches, whatever git ignores.
_CACHES = ("__pycache__", ".ruff_cache", ".pytest_cache", ".hypothesis", ".egg-info")
_TREE_AT_START = pytest.StashKey[frozenset[str] | None]()


def tree_status() -> frozenset[str] | None:
    """`git status --porcelain --ignored` of the checkout, caches left out (None outside
    a git checkout)."""
    try:
        status = subprocess.run(
            ["git", "status", "--porcelain", "--ignored"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    if status.returncode != 0:
        return None
    return frozenset(
        line for line in status.stdout.splitlines() if not any(c in line for c in _CACHES)
    )


def pytest_sessionstart(session):
    session.config.stash[_TREE_AT_START] = tree_status()


def pytest_collection_modifyitems(config, items):
    # tests/test_clean_tree.py runs last: it checks what the others left in the tree.
    items.sort(key=lambda item: item.path.name == "test_clean_tree.py")


@pytest.fixture
def tree_changes(request):
    """tree_changes() -> what `tree_status()` has now that it had not as the session
    started (None outside a git checkout)."""
    at_start = request.config.stash[_TREE_AT_START]

    def changes() -> list[str] | None:
        now = tree_status()
        return None if at_start is None or now is None else sorted(now - at_start)

    return changes


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "needs_tool(package): runs a system tool (SYSTEM_TOOLS in tests/conftest.py); "
        "skipped where it is missing, failed under CI=true",
    )
    config.addinivalue_line(
        "markers",
        "needs_package(module): imports an optional package (OPTIONAL_PACKAGES in "
        "tests/conftest.py); skipped where it is missing, failed under CI=true",
    )


def _skip_or_fail(message: str) -> None:
    if os.environ.get("CI", "").lower() in ("true", "1"):
        pytest.fail(f"CI=true and {message}", pytrace=False)
    pytest.skip(message)


def pytest_runtest_setup(item):
    # One place for every test that needs a system tool: a fresh machine skips them with
    # the package to install; CI, which installs them all, must never skip one.
    for marker in item.iter_markers("needs_tool"):
        (package,) = marker.args
        if any(shutil.which(name) for name in SYSTEM_TOOLS[package]):
            continue
        _skip_or_fail(f"needs `{SYSTEM_TOOLS[package][0]}`: apt-get install -y {package}")
    for marker in item.iter_markers("needs_package"):
        (module,) = marker.args
        if importlib.util.find_spec(module) is None:
            _skip_or_fail(f"needs {module}: {OPTIONAL_PACKAGES[module]}")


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


#: Tiny settings over the A1 recipes: one random and one MPC episode of 0.2 s, a tiny planner.
TINY_A1_TRAINING = (
    "episodes=1",
    "random_episodes=1",
    "episode_duration_s=0.2",
    "epochs_per_episode=1",
    "batch_size=32",
    "mpc.planner_options={population: 16, iterations: 1, horizon: 2}",
)
TINY_A1_META_TRAINING = (
    "reptile.outer_iterations=4",
    "reptile.inner_steps=1",
    "reptile.inner_batch_size=32",
    "reptile.joint_fit_steps=2",
    "reptile.log_every=2",
)


def _needs_the_a1_model():
    if importlib.util.find_spec("pybullet_data") is None:
        _skip_or_fail('the A1 model comes with pybullet: pip install -e ".[a1]"')


@pytest.fixture(scope="session")
def tiny_a1_models(tmp_path_factory):
    """Stand-ins for the A1's models, made by the shipped recipes (recipes/experts/a1*.yaml,
    recipes/meta/a1_three_conditions.yaml) on tiny settings and laid out as
    models/learned is: ROOT/experts/{a1, a1_slippery, a1_damaged_motor} (the last two
    fine-tuned from the first, as their recipes say) and ROOT/meta/a1_three_conditions.
    Returns ROOT; `a1_models_shipped` makes them the shipped ones."""
    from drake_metaloco.blocks.controllers import registry
    from drake_metaloco.programs import meta_train, train

    _needs_the_a1_model()
    root = tmp_path_factory.mktemp("learned")
    recipes = Path(__file__).resolve().parents[1] / "recipes"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(registry, "learned_root", lambda kind: root / kind)
        for name in ("a1", "a1_slippery", "a1_damaged_motor"):  # a1 first: the others' start
            sets = [item for s in TINY_A1_TRAINING for item in ("--set", s)]
            recipe = recipes / "experts" / f"{name}.yaml"
            argv = ["--recipe", recipe, *sets, "--out", root / "experts" / name]
            assert train.main([str(arg) for arg in argv]) == 0, name
        sets = [item for s in TINY_A1_META_TRAINING for item in ("--set", s)]
        recipe = recipes / "meta" / "a1_three_conditions.yaml"
        argv = ["--recipe", recipe, *sets, "--out", root / "meta" / "a1_three_conditions"]
        assert meta_train.main([str(arg) for arg in argv]) == 0
    return root


@pytest.fixture
def a1_models_shipped(tiny_a1_models, monkeypatch):
    """The tiny A1 models as the shipped ones: `expert:a1`, `meta:a1_three_conditions`…"""
    from drake_metaloco.blocks.controllers import registry

    monkeypatch.setattr(registry, "learned_root", lambda kind: tiny_a1_models / kind)
    return tiny_a1_models
