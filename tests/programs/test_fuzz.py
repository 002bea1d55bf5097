"""Fuzzed bad input: for generated bad values of every program's flags, controller options
and recipe fields, the program exits 2 with one line, no traceback, and leaves nothing
behind. The programs' main(argv) runs in-process; about a minute in all (EXAMPLES)."""

import contextlib
import dataclasses
import io
import math
import os
import shutil
import string
import tempfile
import typing
from pathlib import Path

import torch
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_metaloco.learning.meta.adaptation import ADAPTATION_SIZES, AdaptationConfig
from drake_metaloco.learning.meta.reptile import ReptileConfig
from drake_metaloco.learning.planning.mpc_config import MpcConfig
from drake_metaloco.learning.planning.options import SIZE_RANGES
from drake_metaloco.learning.yaml_limits import MAX_YAML_DEPTH, MAX_YAML_NODES
from drake_metaloco.programs import meta_train, simulate, train
from drake_metaloco.programs.meta_train import REPTILE_SIZES, MetaTrainingRecipe
from drake_metaloco.programs.train_recipe import MAX_TRAINING_SEED, TrainingConfig
from drake_metaloco.studies import evaluate
from drake_metaloco.studies.runner import MAX_EPISODES

#: Examples per test: the suite's fuzzing tries the sum of these per run (see the report).
EXAMPLES = {"flags": 500, "training": 1000, "meta_training": 1000, "controllers": 300, "study": 500}
EXAMPLES |= {"yaml_limits": 200, "loaders": 60, "sizes": 300, "output_paths": 150}


def fuzz(examples: int) -> settings:
    """No deadline (a controller loads in a variable time), no example database (CI)."""
    return settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow],
        database=None,
    )


def refused_leaving_nothing(program, argv: list[str]) -> str:
    """Runs `program.main(argv)` in an empty folder (--out and any default output in it):
    asserts exit 2, one line "error: ...", no traceback and the folder still empty."""
    with tempfile.TemporaryDirectory() as folder:
        argv = [arg.replace("{OUT}", str(Path(folder) / "out")) for arg in argv]
        stderr = io.StringIO()
        with (
            contextlib.chdir(folder),
            contextlib.redirect_stderr(stderr),
            contextlib.redirect_stdout(io.StringIO()),
        ):
            try:
                code = program.main(argv)
            except SystemExit as exit:  # argparse's refusals
                code = exit.code
        lines = stderr.getvalue().strip().splitlines()
        assert code == 2, (argv, code, lines)
        assert len(lines) == 1 and lines[0].startswith("error: "), (argv, lines)
        assert "Traceback" not in lines[0]
        assert os.listdir(folder) == [], (argv, os.listdir(folder))
    return lines[0]


# Values ---------------------------------------------------------------------------------

LETTERS = st.text(string.ascii_lowercase, min_size=1, max_size=8).map(lambda text: "x" + text)
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
FRACTIONAL = st.floats(-1e6, 1e6).filter(lambda value: not value.is_integer())
ANYTHING = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    LETTERS,
    st.lists(st.integers(), max_size=3),
    st.dictionaries(LETTERS, st.integers(), max_size=2),
)


def _fits(value, hint) -> bool:
    """Whether `value` is of the annotation `hint`: the test's own reading of the types."""
    options = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union,) else ()
    if options or str(type(hint)) == "<class 'types.UnionType'>":
        return any(_fits(value, option) for option in typing.get_args(hint))
    if hint is type(None):
        return value is None
    if typing.get_origin(hint) is typing.Literal:
        return value in typing.get_args(hint) and isinstance(value, str)
    if hint is bool:
        return type(value) is bool
    if hint is int:
        return type(value) is int
    if hint is float:
        return type(value) in (int, float) and math.isfinite(value)
    if hint is str:
        return type(value) is str
    if typing.get_origin(hint) is list:
        return type(value) is list and all(_fits(v, typing.get_args(hint)[0]) for v in value)
    return True  # a type this test does not generate for


def _typed_fields(schema, prefix: str = "", skip: tuple[str, ...] = ()) -> dict[str, object]:
    hints = typing.get_type_hints(schema)
    return {
        prefix + field.name: hints[field.name]
        for field in dataclasses.fields(schema)
        if field.init and field.name not in skip
    }


#: Every recipe field a generated value of the wrong type is tried on.
TRAINING_FIELDS = _typed_fields(TrainingConfig, skip=("mpc",)) | _typed_fields(
    MpcConfig,
    "mpc.",
    skip=("planner_options", "reward_options", "action_half_range", "nominal_joint_positions")
    + ("stance_after_loss",),
)
META_FIELDS = (
    _typed_fields(MetaTrainingRecipe, skip=("reptile", "adaptation", "planner_options"))
    | _typed_fields(ReptileConfig, "reptile.")
    | _typed_fields(AdaptationConfig, "adaptation.")
)

#: Ranges the training recipe states (TrainingConfig.__post_init__): values outside.
TRAINING_RANGES = {
    "episodes": (0, 100_000),
    "random_episodes": (1, 100_000),
    "seed": (0, MAX_TRAINING_SEED),
    "epochs_per_episode": (1, 10_000),
    "batch_size": (1, 1_000_000),
}


@st.composite
def bad_field(draw, fields: dict[str, object]) -> tuple[str, object]:
    name = draw(st.sampled_from(sorted(fields)))
    value = draw(ANYTHING.filter(lambda value: not _fits(value, fields[name])))
    return name, value


@st.composite
def out_of_range(draw) -> tuple[str, object]:
    name = draw(st.sampled_from(sorted(TRAINING_RANGES)))
    low, high = TRAINING_RANGES[name]
    return name, draw(st.one_of(st.integers(max_value=low - 1), st.integers(min_value=high + 1)))


def yaml_text(value) -> str:
    """`value` as --set writes it (YAML in one line)."""
    return yaml.safe_dump(value, default_flow_style=True).removesuffix("\n...\n").strip()


# Recipes --------------------------------------------------------------------------------


@fuzz(EXAMPLES["training"])
@given(st.one_of(bad_field(TRAINING_FIELDS), out_of_range()))
def test_a_bad_training_recipe_field_is_refused_by_name(setting):
    name, value = setting
    line = refused_leaving_nothing(train, ["--set", f"{name}={yaml_text(value)}", "--out", "{OUT}"])
    assert name.rpartition(".")[2] in line or "scenario" in line, line


@fuzz(EXAMPLES["meta_training"])
@given(bad_field(META_FIELDS))
def test_a_bad_meta_training_recipe_field_is_refused_by_name(setting):
    name, value = setting
    argv = ["--set", "experts=[default]", "--set", f"{name}={yaml_text(value)}", "--out", "{OUT}"]
    line = refused_leaving_nothing(meta_train, argv)
    assert name.rpartition(".")[2] in line or "expert" in line, line


# Flags ----------------------------------------------------------------------------------

BAD_DURATIONS = st.one_of(
    st.floats(max_value=0.0), st.floats(min_value=3600.001), NON_FINITE, LETTERS
).map(str)
BAD_COUNTS = st.one_of(st.integers(max_value=0), LETTERS, FRACTIONAL).map(str)
#: Threads beyond this machine's cores, as well as none or a text.
BAD_THREADS = st.one_of(BAD_COUNTS, st.integers(min_value=(os.cpu_count() or 1) + 1).map(str))
BAD_SEEDS = st.one_of(st.integers(max_value=-1), st.integers(min_value=2**31), LETTERS).map(str)

SIMULATE_FLAGS = {
    "--duration": BAD_DURATIONS,
    "--seed": BAD_SEEDS,
    "--threads": BAD_THREADS,
    "--scenario": LETTERS,
    "--controller": st.one_of(
        LETTERS, LETTERS.map("expert:".__add__), LETTERS.map("meta:".__add__)
    ),
}


@fuzz(EXAMPLES["flags"])
@given(
    st.sampled_from(sorted(SIMULATE_FLAGS)).flatmap(
        lambda f: st.tuples(st.just(f), SIMULATE_FLAGS[f])
    )
)
def test_a_bad_simulate_flag_is_refused(flag_value):
    flag, value = flag_value
    argv = ["--controller", "stand", "--no-replay", "--duration", "0.04", f"{flag}={value}"]
    refused_leaving_nothing(simulate, argv)


STUDY_FLAGS = {
    "--study": LETTERS,
    "--episodes": st.one_of(BAD_COUNTS, st.integers(min_value=MAX_EPISODES + 1).map(str)),
    "--seed": st.one_of(st.integers(max_value=-1), st.integers(min_value=1_000_001), LETTERS).map(
        str
    ),
    "--workers": BAD_COUNTS,
    "--duration": BAD_DURATIONS,
    "--executor": LETTERS,
    "--threads": BAD_THREADS,
    "--rerun": LETTERS,
}


@fuzz(EXAMPLES["study"])
@given(
    st.sampled_from(sorted(STUDY_FLAGS)).flatmap(lambda f: st.tuples(st.just(f), STUDY_FLAGS[f]))
)
def test_a_bad_evaluate_flag_is_refused(flag_value):
    flag, value = flag_value
    argv = ["--study", "expert", "--episodes", "1", "--out", "{OUT}", f"{flag}={value}"]
    refused_leaving_nothing(evaluate, argv)


# Controller options ----------------------------------------------------------------------

# The shipped expert's planner (iCEM) and the meta adapter: each option's bad values.
INTEGERS_FROM = {"horizon": 1, "population": 2, "iterations": 1, "window": 1, "inner_steps": 0}
#: The largest each may be (beyond it: a memory estimate's or the adapter's bound).
INTEGERS_TO = {key: SIZE_RANGES.get(key, ADAPTATION_SIZES.get(key))[1] for key in INTEGERS_FROM}
FLOATS_IN = {  # (low, high, low included, high included)
    "discount": (0.0, 1.0, False, True),
    "elite_fraction": (0.0, 1.0, False, True),
    "keep_elite_fraction": (0.0, 1.0, True, True),
    "momentum": (0.0, 1.0, True, False),
    "noise_exponent": (0.0, math.inf, True, True),
    "population_decay": (1.0, math.inf, True, True),
    "learning_rate": (0.0, math.inf, False, True),
    "temperature": (0.0, math.inf, False, True),
    "switch_probability": (0.0, 1.0, False, True),
}
FLAGS = ("stop_at_predicted_fall", "return_mean_elites", "adapt_weights", "choose_condition")
ADAPTER = {"window", "inner_steps", "learning_rate", "temperature", "switch_probability"}
ADAPTER |= {"adapt_weights", "choose_condition"}


def _bad_option_values(key: str):
    wrong_type = st.one_of(LETTERS, st.just("[1]"), st.just("{}"))
    if key in INTEGERS_FROM:
        low = INTEGERS_FROM[key]
        above = st.integers(min_value=INTEGERS_TO[key] + 1).map(str)
        return st.one_of(
            wrong_type, st.integers(max_value=low - 1).map(str), above, FRACTIONAL.map(repr)
        )
    if key in FLAGS:
        return st.one_of(wrong_type, st.integers().map(str))
    low, high, low_in, high_in = FLOATS_IN[key]
    below = st.floats(max_value=low, exclude_max=low_in, allow_nan=False)
    above = (
        st.floats(min_value=high, exclude_min=high_in, allow_nan=False)
        if high < math.inf
        else st.nothing()
    )
    return st.one_of(
        wrong_type, st.sampled_from(["NaN", "Infinity"]), below.map(repr), above.map(repr)
    )


OPTIONS = sorted(INTEGERS_FROM.keys() | FLOATS_IN.keys() | set(FLAGS))


@fuzz(EXAMPLES["controllers"])
@given(st.sampled_from(OPTIONS).flatmap(lambda k: st.tuples(st.just(k), _bad_option_values(k))))
def test_a_bad_controller_option_is_refused_by_name(option):
    key, value = option
    controller = "meta:four_conditions" if key in ADAPTER else "expert:default"
    argv = ["--controller", f"{controller}?{key}={value}", "--no-replay", "--duration", "0.04"]
    line = refused_leaving_nothing(simulate, argv)
    assert key in line or "model rows per step" in line, line


# YAML beyond its limits ------------------------------------------------------------------


@st.composite
def yaml_beyond_a_limit(draw) -> tuple[str, str]:
    """YAML text past one limit, and the limit's name: an alias bomb of random width and
    depth, flow or block nesting of random depth and kind."""
    kind = draw(st.sampled_from(["alias", "flow", "block"]))
    if kind == "alias":
        width = draw(st.integers(2, 12))
        levels = next(n for n in range(1, 60) if width ** (n + 1) > MAX_YAML_NODES)
        lines = ["l0: &l0 [" + ", ".join(["x"] * width) + "]"]
        for i in range(1, draw(st.integers(levels, levels + 3)) + 1):
            lines.append(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]")
        return "\n".join(lines) + "\n", "alias-expansion limit"
    depth = draw(st.integers(MAX_YAML_DEPTH + 1, 3000 if kind == "flow" else 200))
    if kind == "flow":
        opens = draw(st.lists(st.sampled_from(["[", "{a: "]), min_size=depth, max_size=depth))
        closes = "".join("]" if bracket == "[" else "}" for bracket in reversed(opens))
        return "seed: " + "".join(opens) + closes + "\n", "nesting limit"
    return "".join(
        " " * i + f"k{i}:\n" for i in range(depth)
    ) + " " * depth + "v\n", "nesting limit"


@fuzz(EXAMPLES["yaml_limits"])
@given(yaml_beyond_a_limit(), st.sampled_from(["scenario-text", "recipe", "set"]))
def test_yaml_beyond_a_limit_is_refused_by_the_limit(text_limit, where):
    text, limit = text_limit
    with tempfile.TemporaryDirectory() as folder:
        recipe = Path(folder) / "recipe.yaml"
        recipe.write_text(text)
        if where == "scenario-text":
            argv = ["--controller", "stand", "--no-replay", "--scenario-text", text]
            line = refused_leaving_nothing(simulate, argv)
        elif where == "recipe":
            line = refused_leaving_nothing(train, ["--recipe", str(recipe), "--out", "{OUT}"])
        else:
            line = refused_leaving_nothing(train, ["--set", f"seed={text}", "--out", "{OUT}"])
    assert limit in line, line


# Files with a pickle payload --------------------------------------------------------------


class Payload:
    """Unpickled, calls `function(*arguments)`: here, writes a marker file."""

    def __init__(self, function, *arguments) -> None:
        self.function, self.arguments = function, arguments

    def __reduce__(self):
        return (self.function, self.arguments)


SHIPPED = Path(__file__).resolve().parents[2] / "models" / "learned"
WEIGHTS = {"expert": ("experts/default", "model.pt"), "meta": ("meta/frictions", "meta_model.pt")}


@fuzz(EXAMPLES["loaders"])
@given(
    st.sampled_from(sorted(WEIGHTS)),
    st.sampled_from(["metadata", "state_dict", "format", "extra"]),
    st.sampled_from(["open", "os_system", "eval"]),
)
def test_weights_with_a_payload_anywhere_are_refused_and_never_run(kind, where, how):
    with tempfile.TemporaryDirectory() as folder:
        marker = Path(folder) / "RAN"
        payload = {
            "open": Payload(open, str(marker), "w"),
            "os_system": Payload(os.system, f"touch {marker}"),
            "eval": Payload(eval, f"open({str(marker)!r}, 'w')"),
        }[how]
        model = Path(folder) / "model"
        shutil.copytree(SHIPPED / WEIGHTS[kind][0], model)
        path = model / WEIGHTS[kind][1]
        contents = torch.load(path, weights_only=True)
        if where == "state_dict":
            contents["state_dict"] = {**contents["state_dict"], "x": payload}
        else:
            contents[where] = payload
        torch.save(contents, path)
        argv = ["--controller", f"{kind}:{model}", "--no-replay", "--duration", "0.04"]
        stderr = io.StringIO()
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            assert simulate.main(argv) == 2
        lines = stderr.getvalue().strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0] and "refused" in lines[0], lines
        assert not marker.exists()


# Sizes beyond a memory estimate -------------------------------------------------------------


META_SIZES = {f"reptile.{key}": bounds for key, bounds in REPTILE_SIZES.items()} | {
    f"adaptation.{key}": bounds for key, bounds in ADAPTATION_SIZES.items()
}
TRAINING_SIZES = {f"mpc.planner_options.{key}": bounds for key, bounds in SIZE_RANGES.items()}
TRAINING_SIZES.pop("mpc.planner_options.num_sequences")  # not an option of the default planner


@st.composite
def size_beyond(draw, sizes: dict[str, tuple[int, int]]) -> tuple[str, int]:
    name = draw(st.sampled_from(sorted(sizes)))
    low, high = sizes[name]
    return name, draw(st.one_of(st.integers(max_value=low - 1), st.integers(min_value=high + 1)))


@fuzz(EXAMPLES["sizes"])
@given(st.one_of(size_beyond(META_SIZES), size_beyond(TRAINING_SIZES)))
def test_a_size_beyond_its_range_is_refused_by_name_before_allocation(setting):
    name, value = setting
    if name.startswith("mpc."):
        argv = ["--set", f"{name}={value}", "--out", "{OUT}"]
        line = refused_leaving_nothing(train, argv)
    else:
        argv = ["--set", "experts=[default]", "--set", f"{name}={value}", "--out", "{OUT}"]
        line = refused_leaving_nothing(meta_train, argv)
    assert f"{name.rpartition('.')[2]} must be in [" in line, line


# Output paths ---------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[2]
SHIPPED_PLACES = (
    "models/learned",
    "models/learned/experts/default",
    "models/learned/experts/default/expert.json",
    "models/learned/meta/four_conditions/meta_model.pt",
    "results",
    "results/table1/report.md",
    "results/pushes",
)


@st.composite
def shipped_output(draw) -> tuple[Path, bool]:
    """A path that resolves into a shipped folder: a shipped place, maybe a new name below
    it, written absolute or through `..` detours, or reached through a symlink made in a
    temporary folder; and whether it goes through that link."""
    place = draw(st.sampled_from(SHIPPED_PLACES))
    below = draw(st.lists(LETTERS, max_size=2))
    detour = draw(st.sampled_from(["", "models/../", "results/../models/../"]))
    through_link = draw(st.booleans())
    return Path(detour + place, *below), through_link


@fuzz(EXAMPLES["output_paths"])
@given(shipped_output(), st.sampled_from(["--output", "--metrics-json", "evaluate --out"]))
def test_an_output_that_resolves_into_a_shipped_folder_is_refused(output, flag):
    relative, through_link = output
    with tempfile.TemporaryDirectory() as links:
        target = ROOT / relative
        if through_link:
            (Path(links) / "shipped").symlink_to(ROOT / relative.parts[0])
            target = Path(links) / "shipped" / Path(*relative.parts[1:])
        existed = target.exists()
        stamp = target.stat().st_mtime_ns if existed else None
        if flag == "evaluate --out":
            argv = ["--study", "velocity_tracking", "--episodes", "1", "--out", str(target)]
            line = refused_leaving_nothing(evaluate, argv)
        else:
            argv = ["--scenario", "default", "--duration", "0.02", flag, str(target)]
            line = refused_leaving_nothing(simulate, argv)
        assert "models/learned" in line or "results" in line, line
        assert target.exists() == existed
        assert (target.stat().st_mtime_ns if existed else None) == stamp
