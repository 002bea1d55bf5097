"""Bounded before it costs: YAML too long, too deep or expanding too far (scenario text and
files, recipes, --set values), scenario lists too long, sizes beyond a memory estimate,
and an unreachable Ray cluster are each refused in one line naming the limit, exit 2,
quickly and before anything is written."""

import shutil
import socket
import time
from pathlib import Path

import pytest

from drake_metaloco.learning.yaml_limits import MAX_YAML_CHARS, MAX_YAML_DEPTH, MAX_YAML_NODES
from drake_metaloco.programs import meta_train, simulate, train
from drake_metaloco.scenario import MAX_LIST_ENTRIES
from drake_metaloco.studies import evaluate, runner
from drake_metaloco.studies.runner import EvaluationError, check_reachable


def laughs(levels: int = 9) -> str:
    """A "billion laughs": each anchor ten aliases of the one before (10**levels values)."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    return "\n".join(lines) + "\n"


DEEP = "[" * 20_000 + "]" * 20_000
BLOCK_DEEP = "".join(" " * i + f"k{i}:\n" for i in range(MAX_YAML_DEPTH + 1)) + " " * 40 + "v\n"
LONG = "description: " + "x" * MAX_YAML_CHARS + "\n"
#: Each limit's YAML as a mapping in block style (a file's) and its message.
LIMITS = {
    "alias": (laughs(), "alias-expansion limit"),
    "deep": (f"description: {DEEP}\n", "nesting limit"),
    "block_deep": (BLOCK_DEEP, "nesting limit"),
    "long": (LONG, f"over the size limit of {MAX_YAML_CHARS}"),
}


def indented(text: str) -> str:
    return "".join("  " + line + "\n" for line in text.splitlines())


def timed_refusal(refused, program, argv) -> str:
    start = time.perf_counter()
    line = refused(program, argv)
    assert time.perf_counter() - start < 2.0, line
    return line


@pytest.mark.parametrize("case", sorted(LIMITS))
def test_scenario_text_beyond_a_yaml_limit_is_refused_quickly(refused, case, tmp_path):
    text, limit = LIMITS[case]
    argv = ["--scenario-text", text, "--controller", "stand", "--output", tmp_path / "r.html"]
    line = timed_refusal(refused, simulate, argv)
    assert line.startswith("error: --scenario-text ") and limit in line, line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("case", sorted(LIMITS))
def test_a_scenario_file_beyond_a_yaml_limit_is_refused_quickly(refused, case, tmp_path):
    text, limit = LIMITS[case]
    scenarios = tmp_path / "scenarios.yaml"
    scenarios.write_text("default:\n" + indented(text))
    argv = ["--scenario-file", scenarios, "--controller", "stand", "--no-replay"]
    line = timed_refusal(refused, simulate, argv)
    assert f"scenario file {scenarios}" in line and limit in line, line


@pytest.mark.parametrize("case", sorted(LIMITS))
@pytest.mark.parametrize("program", [train, meta_train], ids=["train", "meta_train"])
def test_a_recipe_or_set_value_beyond_a_yaml_limit_is_refused_quickly(
    refused, case, program, tmp_path
):
    text, limit = LIMITS[case]
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(text)
    out = tmp_path / "out"
    line = timed_refusal(refused, program, ["--recipe", recipe, "--out", out])
    assert f"recipe {recipe}" in line and limit in line, line
    line = timed_refusal(refused, program, ["--set", f"seed={text}", "--out", out])
    assert "--set seed" in line and limit in line, line
    assert not out.exists()


def test_the_shipped_scenarios_and_recipes_are_within_the_limits():
    from drake_metaloco.learning.yaml_limits import check_yaml_limits
    from drake_metaloco.scenario import default_scenarios_file

    root = Path(__file__).resolve().parents[2]
    files = [default_scenarios_file(), *root.glob("recipes/**/*.yaml")]
    files += root.glob("models/learned/*/*/recipe.yaml")
    assert len(files) > 30
    for path in files:
        check_yaml_limits(path.read_text(), str(path))
    assert 12 * MAX_LIST_ENTRIES["pushes"] <= MAX_YAML_NODES  # the longest list fits


PUSH = "{start_s: 1.0, duration_s: 0.1, force_N: [1.0, 0.0, 0.0]}"
FAULT = "{joint: front_left_knee}"
AMPUTATION = "{leg: front_left, start_s: 1.0}"


@pytest.mark.parametrize(
    "field, entry",
    [("pushes", PUSH), ("motor_faults", FAULT), ("amputations", AMPUTATION)],
)
def test_a_scenario_list_longer_than_its_bound_is_refused_by_name(refused, field, entry):
    most = MAX_LIST_ENTRIES[field]
    text = f"{field}: [" + ", ".join([entry] * (most + 1)) + "]"
    argv = ["--scenario-text", text, "--controller", "stand", "--no-replay"]
    line = timed_refusal(refused, simulate, argv)
    assert f"{field} has {most + 1} entries; at most {most}" in line, line


@pytest.mark.parametrize("field", ["command", "friction"])
def test_a_schedule_of_too_many_knots_is_refused_by_name(refused, field):
    knots = 10_001
    times = ", ".join(["1.0"] * knots)
    text = f"{field}: {{times_s: [{times}], values: [{times}]}}"
    argv = ["--scenario-text", text, "--controller", "stand", "--no-replay"]
    assert f"{field}: {knots} times_s and values; at most 10000" in refused(simulate, argv)


@pytest.mark.parametrize(
    "setting, message",
    [
        ("reptile.latent_dim=1000000000", "reptile.latent_dim must be in [1, 1000]"),
        ("reptile.inner_batch_size=0", "reptile.inner_batch_size must be in [1, 1000000]"),
        ("reptile.outer_iterations=100000000000", "reptile.outer_iterations must be in"),
        ("adaptation.window=1000000000", "adaptation.window must be in [1, 10000]"),
        ("pooled_epochs=1000000", "pooled_epochs must be in [1, 10000]"),
    ],
)
def test_a_meta_training_size_beyond_its_range_is_refused_by_name(
    refused, setting, message, tmp_path
):
    argv = ["--set", "experts=[default]", "--set", setting, "--out", tmp_path / "out"]
    assert message in timed_refusal(refused, meta_train, argv)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "setting, message",
    [
        ("mpc.planner_options={horizon: 1000000000}", "horizon must be in [1, 1000]"),
        ("mpc.planner_options={population: -5}", "population must be in [2, 100000], got -5"),
        ("mpc.planner_options={population: 100000, horizon: 100}", "model rows per step"),
    ],
)
def test_a_training_planner_too_large_is_refused_before_the_run(
    refused, setting, message, tmp_path
):
    line = timed_refusal(refused, train, ["--set", setting, "--out", tmp_path / "out"])
    assert message in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("episodes", ["0", "1001", "1000000000"])
def test_study_episodes_beyond_the_range_are_refused(refused, episodes, tmp_path):
    argv = ["--study", "expert", "--episodes", episodes, "--out", tmp_path / "out"]
    assert f"--episodes must be in [1, 1000], got {episodes}" in refused(evaluate, argv)
    assert not (tmp_path / "out").exists()


def _closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_an_unreachable_ray_cluster_is_an_error_within_30_s(refused, tmp_path, monkeypatch):
    assert runner.RAY_CONNECT_TIMEOUT_S <= 25  # Ray's import and connection included
    monkeypatch.setattr(runner, "RAY_CONNECT_TIMEOUT_S", 8.0)  # the test's own, shorter
    port = _closed_port()
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}", "10.255.255.1:6379"):
        start = time.perf_counter()
        argv = ["--study", "expert", "--executor", f"ray:{address}", "--out", tmp_path / "o"]
        line = refused(evaluate, argv)
        assert time.perf_counter() - start < 12
        assert f"cannot reach the Ray cluster at {address}" in line or "needs Ray" in line, line
    assert not (tmp_path / "o").exists()


def test_the_reachability_probe_names_the_address_and_times_out():
    port = _closed_port()
    with pytest.raises(EvaluationError, match=rf"cannot reach the Ray cluster at 127.0.0.1:{port}"):
        check_reachable(f"127.0.0.1:{port}", 2.0)
    with pytest.raises(EvaluationError, match="needs HOST:PORT, ray://HOST:PORT or auto"):
        check_reachable("nowhere", 1.0)
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        check_reachable(f"ray://127.0.0.1:{server.getsockname()[1]}", 2.0)


def test_a_model_settings_file_nested_too_deep_is_refused_by_name(refused, tmp_path):
    folder = tmp_path / "expert"
    shutil.copytree(Path(__file__).resolve().parents[2] / "models/learned/experts/default", folder)
    (folder / "expert.json").write_text("[" * 200_000 + "]" * 200_000)
    line = refused(simulate, ["--controller", f"expert:{folder}", "--no-replay"])
    assert f"{folder / 'expert.json'} nests its JSON too deep" in line, line
