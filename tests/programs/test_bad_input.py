"""Every bad value on a command line or in a recipe is refused by name before any work:
exit 2, one line, nothing written."""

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


def test_zero_threads_is_refused_by_name(tmp_path, refused):
    for program in (simulate, train):
        line = refused(
            program,
            ["--threads", "0", "--out" if program is train else "--output", tmp_path / "out"],
        )
        assert "--threads must be at least 1, got 0" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "setting, message",
    [
        ("learning_rate=.nan", "learning_rate must be a finite number, got nan"),
        ("learning_rate=-1", "learning_rate must be in (0, 1], got -1"),
        ("learning_rate=1e-3", "(YAML reads 1e-3 as text: write 1.0e-3 or 1.0e+3)"),
        ("batch_size=0", "batch_size must be in [1, 1e+06], got 0"),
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
