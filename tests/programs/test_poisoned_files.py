"""Nothing loaded runs code: a pickle payload planted in each kind of file the project reads
(a training checkpoint, an expert's weights, a meta-model, a dataset, a study's series,
a recipe, a scenario file, a model's settings) is refused by a one-line error naming the
file, exit 2 where a program reads it, and the payload never runs (its marker file is
never written). A scan of the source shows every torch.load and np.load is the safe one."""

import ast
import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from drake_metaloco.learning.dataset import TransitionDataset
from drake_metaloco.learning.models.file_format import load_tagged
from drake_metaloco.programs import meta_train, simulate, train
from drake_metaloco.programs.recipes import recipe_text
from drake_metaloco.programs.train_recipe import TrainingConfig
from drake_metaloco.studies.runner import EpisodeTask, EvaluationError, series_of, task_fields

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "models" / "learned"


class Payload:
    """Unpickled, it would create `marker` (builtins.open): the test's sign that it ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.fixture
def marker(tmp_path) -> Path:
    path = tmp_path / "PAYLOAD_RAN"
    yield path
    assert not path.exists(), "the planted payload ran"


def _poison_torch_file(path: Path, marker: Path) -> None:
    """`path`'s contents (a tagged dict) with a payload among them, as torch.save writes."""
    contents = torch.load(path, map_location="cpu", weights_only=True)
    contents["metadata"] = {"note": Payload(marker)}
    torch.save(contents, path)


def _copy_model(kind: str, name: str, tmp_path: Path) -> Path:
    folder = tmp_path / name
    shutil.copytree(SHIPPED / kind / name, folder)
    return folder


def test_a_training_checkpoint_with_a_payload_is_refused_when_train_resumes(
    tmp_path, marker, refused
):
    run = tmp_path / "run"
    run.mkdir()
    (run / "recipe.yaml").write_text(recipe_text(TrainingConfig().to_dict()))
    checkpoint = {"format": "drake_metaloco.training_checkpoint", "rows": [Payload(marker)]}
    torch.save(checkpoint, run / "checkpoint.pt")
    line = refused(train, ["--out", run])  # the same command resumes the run
    assert f"{run / 'checkpoint.pt'}: refused" in line and "nothing in it was run" in line
    assert "weights_only=False" not in line  # torch's advice would run it


@pytest.mark.parametrize(
    "kind, name, file, prefix",
    [
        ("experts", "default", "model.pt", "expert"),
        ("meta", "frictions", "meta_model.pt", "meta"),
    ],
)
def test_weights_with_a_payload_are_refused_by_simulate(
    tmp_path, marker, refused, kind, name, file, prefix
):
    folder = _copy_model(kind, name, tmp_path)
    _poison_torch_file(folder / file, marker)
    argv = ["--controller", f"{prefix}:{folder}", "--duration", "0.04", "--no-replay"]
    line = refused(simulate, argv)
    assert str(folder / file) in line and "refused" in line, line


def test_a_dataset_or_series_with_pickled_objects_is_refused_by_name(tmp_path, marker):
    dataset = tmp_path / "dataset.npz"
    np.savez(dataset, format_version=np.array(2), states=np.array([Payload(marker)], object))
    with pytest.raises(ValueError, match=r"dataset.npz: not a readable dataset file \(Object"):
        TransitionDataset.load(dataset)
    out, row = tmp_path / "study", {"row": "r", "column": "c", "controller": "stand"}
    row |= {"scenario": "default", "seed": 1, "key": "k"}
    series = out / "series" / EpisodeTask(**task_fields(row)).series_name
    series.parent.mkdir(parents=True)
    np.savez(series, time_s=np.array([Payload(marker)], object))
    with pytest.raises(EvaluationError, match=rf"{series.name}: not a readable series file"):
        series_of(row, out)


def test_a_meta_training_expert_with_a_poisoned_dataset_is_refused(tmp_path, marker, refused):
    folder = _copy_model("experts", "default", tmp_path)
    np.savez(folder / "dataset.npz", states=np.array([Payload(marker)], object))
    line = refused(meta_train, ["--set", f"experts=[{folder}]", "--out", tmp_path / "meta"])
    assert str(folder / "dataset.npz") in line, line
    assert not (tmp_path / "meta").exists()


def test_settings_with_python_tags_or_pickle_bytes_are_refused_by_name(tmp_path, marker, refused):
    tag = f"!!python/object/apply:builtins.open [{str(marker)!r}, w]"
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(f"episodes: {tag}\n")
    line = refused(train, ["--recipe", recipe, "--out", tmp_path / "run"])
    assert f"recipe {recipe} is not valid YAML" in line and "python/object" in line
    line = refused(train, ["--set", f"episodes={tag}", "--out", tmp_path / "run"])
    assert "--set episodes: not a YAML value" in line
    scenarios = tmp_path / "scenarios.yaml"
    scenarios.write_text(f"default:\n  description: {tag}\n")
    argv = ["--scenario-file", scenarios, "--controller", "stand", "--no-replay"]
    assert str(scenarios) in refused(simulate, argv)
    folder = _copy_model("experts", "default", tmp_path)
    (folder / "expert.json").write_bytes(pickle.dumps(Payload(marker)))
    line = refused(simulate, ["--controller", f"expert:{folder}", "--no-replay"])
    assert str(folder / "expert.json") in line
    assert not (tmp_path / "run").exists()


def test_a_tagged_file_names_what_it_refused():
    with pytest.raises(FileNotFoundError, match="no forward-model file at"):
        load_tagged("/nonexistent/model.pt", "x", 1, "forward-model")


def test_every_shipped_model_still_loads():
    from drake_metaloco.learning.models.forward_model import ForwardModel
    from drake_metaloco.learning.models.meta_model import MetaModel

    experts = sorted(SHIPPED.glob("experts/*/model.pt"))
    metas = sorted(SHIPPED.glob("meta/*/meta_model.pt"))
    assert len(experts) >= 20 and len(metas) >= 5
    for path in experts:
        ForwardModel.load(path)
    for path in metas:
        MetaModel.load(path)
    for path in sorted(SHIPPED.glob("*/*/*.json")):
        json.loads(path.read_text())


def _loads(tree: ast.AST) -> list[ast.Call]:
    return [
        node
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and node.func.attr == "load"
        and isinstance(node.func.value, ast.Name)
        and node.func.value.id in ("torch", "np", "numpy")
    ]


def _keyword(call: ast.Call, name: str) -> object:
    for keyword in call.keywords:
        if keyword.arg == name and isinstance(keyword.value, ast.Constant):
            return keyword.value.value
    return None


def _sources() -> list[tuple[str, str]]:
    files = [*ROOT.glob("drake_metaloco/**/*.py"), *ROOT.glob("benchmarks/**/*.py")]
    sources = [(str(path.relative_to(ROOT)), path.read_text()) for path in files]
    for notebook in ROOT.glob("notebooks/*.ipynb"):
        cells = json.loads(notebook.read_text())["cells"]
        code = [c for c in cells if c["cell_type"] == "code"]
        text = "\n".join("".join(c["source"]) for c in code)
        lines = [line for line in text.splitlines() if not line.lstrip().startswith(("!", "%"))]
        sources.append((notebook.name, "\n".join(lines)))
    return sources


def test_every_torch_load_is_weights_only_and_every_np_load_refuses_pickles():
    found = 0
    for name, source in _sources():
        for call in _loads(ast.parse(source)):
            found += 1
            if call.func.value.id == "torch":
                assert _keyword(call, "weights_only") is True, f"{name}:{call.lineno}"
            else:
                assert _keyword(call, "allow_pickle") is False, f"{name}:{call.lineno}"
    assert found >= 4  # file_format, peers_pets, dataset, runner
