"""Shipped model folders are alike, and each one's checked-in recipe is what made it."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from drake_metaloco.programs.meta_train import MetaTrainingRecipe
from drake_metaloco.programs.train_recipe import TrainingConfig

ROOT = Path(__file__).resolve().parents[1]
LEARNED = ROOT / "models" / "learned"
EXPERTS = sorted(p for p in (LEARNED / "experts").iterdir() if p.is_dir())
META = sorted(p for p in (LEARNED / "meta").iterdir() if p.is_dir())


@pytest.mark.parametrize("folder", EXPERTS + META, ids=lambda p: p.name)
def test_every_model_folder_has_its_recipe_weights_log_and_card(folder):
    names = {p.name for p in folder.iterdir()}
    common = {"recipe.yaml", "MODEL.md"}
    if folder.parent.name == "meta":
        expected = common | {"meta_model.pt", "meta.json", "meta_training_log.csv"}
        expected |= {"meta_learning_curve.png"}
    elif "pooled" in yaml.safe_load((folder / "recipe.yaml").read_text()):
        expected = common | {"model.pt", "expert.json"}  # one fit, no episodes to log
    else:
        expected = common | {"model.pt", "expert.json", "training_log.csv", "learning_curve.png"}
    assert expected <= names
    assert not {"checkpoint.pt", "training_config.json", "HISTORY.md"} & names
    for path in folder.glob("*.json"):
        text = path.read_text()
        assert "/work/" not in text and "/home/" not in text and "/tmp/" not in text, path


@pytest.mark.parametrize("folder", EXPERTS, ids=lambda p: p.name)
def test_the_checked_in_recipe_resolves_to_the_experts_own(folder):
    recipe = yaml.safe_load(
        (
            ROOT / "recipes" / ("meta" if _pooled(folder) else "experts") / f"{folder.name}.yaml"
        ).read_text()
    )
    shipped = yaml.safe_load((folder / "recipe.yaml").read_text())
    if _pooled(folder):
        assert MetaTrainingRecipe.from_dict(recipe).to_dict() == shipped
        return
    resolved = TrainingConfig.from_dict(recipe).resolved().to_dict()
    for field in ("nominal_joint_positions", "stance_after_loss"):  # optimised: to 1e-6 rad
        ours, theirs = resolved["mpc"].pop(field), shipped["mpc"].pop(field)
        assert (ours is None) == (theirs is None)
        if ours is not None:
            np.testing.assert_allclose(ours, theirs, atol=1e-6)
    assert resolved == shipped
    expert = json.loads((folder / "expert.json").read_text())
    assert f"--recipe recipes/experts/{folder.name}.yaml" in expert["training"]["command"]


@pytest.mark.parametrize("folder", META, ids=lambda p: p.name)
def test_the_checked_in_meta_recipe_is_the_models_own(folder):
    recipe = yaml.safe_load((ROOT / "recipes" / "meta" / f"{folder.name}.yaml").read_text())
    shipped = yaml.safe_load((folder / "recipe.yaml").read_text())
    assert MetaTrainingRecipe.from_dict(recipe).to_dict() == shipped
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["adaptation"] == shipped["adaptation"]


def _pooled(folder: Path) -> bool:
    return "pooled" in yaml.safe_load((folder / "recipe.yaml").read_text())
