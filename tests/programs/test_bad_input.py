"""Every bad value on a command line or in a recipe is refused by name before any work:
exit 2, one line, nothing written."""

import json
import os
import shutil
from pathlib import Path

import pytest

from drake_metaloco.programs import meta_train, simulate, train
from drake_metaloco.studies import evaluate

BAD_DURATIONS = ["1e9", "inf", "nan", "-1", "0"]


@pytest.mark.parametrize("duration", BAD_DURATIONS)
def test_a_duration_out_of_a_scenarios_range_is_refused_by_simulate_and_evaluate(
    tmp_path, refused, duration
):
    expected = f"--duration must be positive and at most 3600 s, got {float(duration)}"
    out = tmp_path / "out"
    assert expected in refused(simulate, ["--duration", duration, "--output", out / "r.html"])
    assert expected in refused(
        evaluate, ["--study", "expert", "--duration", duration, "--out", out]
    )
    assert not out.exists()


@pytest.mark.parametrize("threads", [0, -1, (os.cpu_count() or 1) + 1, 100_000])
def test_threads_beyond_the_cores_are_refused_by_name(tmp_path, refused, threads):
    out = ["--out", tmp_path / "out"]
    cores = os.cpu_count() or 1
    for program, argv in (
        (simulate, ["--output", tmp_path / "out"]),
        (train, out),
        (meta_train, ["--set", "experts=[default]", *out]),
        (evaluate, ["--study", "expert", *out]),
    ):
        line = refused(program, ["--threads", str(threads), *argv])
        assert f"--threads must be in [1, {cores}] (this machine's cores), got {threads}" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("threads", [None, 2])
def test_meta_train_and_evaluate_apply_the_threading_rule(tmp_path, refused, threads):
    import torch

    flags = [] if threads is None else ["--threads", threads]
    (tmp_path / "file").write_text("")  # an --out refused after the threads are set
    try:
        for program, argv in (
            (meta_train, ["--set", "experts=[default]"]),
            (evaluate, ["--study", "expert"]),
        ):
            torch.set_num_threads(3)
            refused(program, [*argv, *flags, "--out", tmp_path / "file"])
            assert torch.get_num_threads() == (threads or 1)
    finally:
        torch.set_num_threads(1)


@pytest.mark.parametrize(
    "setting, message",
    [
        ("learning_rate=.nan", "learning_rate must be a finite number, got nan"),
        ("learning_rate=-1", "learning_rate must be in (0, 1], got -1"),
        ("learning_rate=1e-3", "(YAML reads 1e-3 as text: write 1.0e-3 or 1.0e+3)"),
        ("batch_size=0", "batch_size must be in [1, 1000000], got 0"),
        ("heldout_fraction=2", "heldout_fraction must be in [0, 0.9], got 2"),
        ("episode_duration_s=.nan", "episode_duration_s must be a finite number, got nan"),
        ("episode_duration_s=1.0e+9", "episode_duration_s must be positive and at most 3600 s"),
        ("seed=-1", "seed must be in [0, 21472], got -1"),
        ("episodes=abc", "episodes must be an integer, got 'abc'"),
        ("episodes=2.5", "episodes must be an integer, got 2.5"),
        ("random_episodes=0", "random_episodes must be in [1, 100000], got 0"),
        ("epochs_per_episode=true", "epochs_per_episode must be an integer, got True"),
        ("condition=3", "condition must be a name, got 3"),
        ("init_from=[a]", "init_from must be a name or null, got ['a']"),
        ("mpc.planner=[]", "mpc.planner must be a name, got []"),  # found by test_fuzz
    ],
)
def test_every_training_recipe_field_is_checked_by_name(tmp_path, refused, setting, message):
    assert message in refused(train, ["--set", setting, "--out", tmp_path / "out"])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "setting, message",
    [
        ("experts=[1]", "experts must be a list of names, got [1]"),
        ("pooled_epochs=abc", "pooled_epochs must be an integer, got 'abc'"),
        ("mirror=2", "mirror must be true or false, got 2"),
        ("reptile.inner_steps=abc", "reptile.inner_steps must be an integer, got 'abc'"),
        ("reptile.meta_step=.nan", "reptile.meta_step must be a finite number, got nan"),
        ("adaptation.learning_rate=x", "adaptation.learning_rate must be a finite number"),
    ],
)
def test_every_meta_training_recipe_field_is_checked_by_name(tmp_path, refused, setting, message):
    argv = ["--set", "experts=[default]", "--set", setting, "--out", tmp_path / "out"]
    assert message in refused(meta_train, argv)
    assert not (tmp_path / "out").exists()


def test_a_binary_recipe_is_refused_by_name(tmp_path, refused):
    recipe = tmp_path / "recipe.yaml"
    recipe.write_bytes(bytes(range(128, 256)))
    for program in (train, meta_train):
        line = refused(program, ["--recipe", recipe, "--out", tmp_path / "out"])
        assert f"recipe {recipe} is not a text file" in line


SHIPPED = Path(__file__).parents[2] / "models" / "learned"


def _model_folder(tmp_path, kind: str, settings: dict | str | None) -> Path:
    """A copy of a shipped model's weights with `settings` as its expert.json or meta.json
    (text as it is; None: no file)."""
    source, weights, name = {
        "expert": (SHIPPED / "experts" / "default", "model.pt", "expert.json"),
        "meta": (SHIPPED / "meta" / "four_conditions", "meta_model.pt", "meta.json"),
    }[kind]
    folder = tmp_path / kind
    folder.mkdir()
    shutil.copy(source / weights, folder / weights)
    if settings is not None:
        text = settings if isinstance(settings, str) else json.dumps(settings)
        (folder / name).write_text(text)
    return folder


def _shipped_settings(kind: str) -> dict:
    path = {"expert": "experts/default/expert.json", "meta": "meta/four_conditions/meta.json"}
    return json.loads((SHIPPED / path[kind]).read_text())


def _with(values: dict, path: str, value) -> dict:
    *parents, leaf = path.split(".")
    target = values
    for parent in parents:
        target = target[parent]
    target[leaf] = value
    return values


@pytest.mark.parametrize(
    "kind, change, message",
    [
        ("expert", None, "expert.json is missing"),
        ("expert", "{not json", "expert.json is not valid JSON"),
        ("expert", "[]", "expert.json must hold a mapping, got list"),
        ("expert", "{}", "expert.json has no mpc field"),
        ("expert", ("mpc.constrained", "yes"), "mpc.constrained must be true or false, got 'yes'"),
        ("expert", ("mpc.max_jerk", -1), "mpc.max_jerk must be in (0, inf], got -1"),
        ("expert", ("mpc.planner", 3), "mpc.planner must be a name, got 3"),
        (
            "expert",
            ("mpc.planner_options.population", "100"),
            "planner option population needs an integer, got '100'",
        ),
        ("meta", None, "meta.json is missing"),
        ("meta", ("adaptation", None), "adaptation must be a mapping"),
        ("meta", ("adaptation.inner_steps", "5"), "adaptation.inner_steps must be an integer"),
        ("meta", ("mpc.constrained", 1), "mpc.constrained must be true or false, got 1"),
    ],
)
def test_a_model_folders_settings_are_checked_by_file_and_field(
    tmp_path, refused, kind, change, message
):
    if change is None or isinstance(change, str):
        settings = change
    else:
        settings = _with(_shipped_settings(kind), *change)
    folder = _model_folder(tmp_path, kind, settings)
    line = refused(
        simulate, ["--controller", f"{kind}:{folder}", "--duration", "0.04", "--no-replay"]
    )
    assert f"{folder}/{kind}.json" in line and message in line, line


@pytest.mark.parametrize(
    "options, message",
    [
        ("population=100000000", "planner option population must be in [2, 100000], got 1000"),
        ("population=-5", "planner option population must be in [2, 100000], got -5"),
        ("horizon=1000000000", "planner option horizon must be in [1, 1000], got 1000000000"),
        ("iterations=1001", "planner option iterations must be in [1, 1000], got 1001"),
        ("population=100000&horizon=1000", "model rows per step; at most 1000000"),
        ("planner=mppi&num_sequences=0", "num_sequences must be in [1, 1000000], got 0"),
    ],
)
def test_a_planner_too_large_for_memory_is_refused_before_it_runs(refused, options, message):
    argv = ["--controller", f"expert:default?{options}", "--duration", "0.04", "--no-replay"]
    assert message in refused(simulate, argv)


@pytest.mark.parametrize(
    "text, message",
    [
        ("friction: 0.3", "friction must be {times_s: [...], values: [...]}, got 0.3"),
        ("pushes: 3", "pushes must be a list of {start_s: ..., duration_s: ..., force_N: [...]"),
        ("duration_s: abc", "duration_s must be a number, got 'abc'"),
        ("frction: 1", "unknown field 'frction'; valid fields: description, controller"),
    ],
)
def test_a_scenario_text_names_the_field_and_the_shape_it_takes(refused, text, message):
    argv = ["--scenario-text", text, "--no-replay", "--duration", "0.04"]
    assert f"invalid scenario 'default' in --scenario-text: {message}" in refused(simulate, argv)
