"""The studies by name."""

import pytest

from drake_metaloco.studies.registry import LISTED, STUDIES, Study, get_study, register, seeds
from drake_metaloco.studies.runner import EvaluationError


def test_every_listed_study_is_registered_in_the_listed_order():
    assert tuple(STUDIES) == LISTED
    assert get_study("table1") is STUDIES["table1"]


def test_an_unknown_study_is_refused_with_the_valid_names():
    with pytest.raises(EvaluationError, match="unknown study 'moon'; valid studies: expert, "):
        get_study("moon")


def test_a_study_registered_twice_or_not_listed_is_refused():
    study = STUDIES["expert"]
    with pytest.raises(ValueError, match="registered twice"):
        register(study)
    with pytest.raises(ValueError, match="not in LISTED"):
        register(Study("moon", "", 1, study.tasks, study.report))
    assert "moon" not in STUDIES


def test_the_seeds_of_a_cell():
    assert seeds(0, 3) == [10_000, 10_001, 10_002]
    assert seeds(2, 1) == [12_000]
