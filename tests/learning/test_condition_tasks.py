"""Per-condition loss weights."""

import pytest
import torch


def test_condition_loss_weights_are_inverse_squared_spreads_with_a_floor():
    from drake_metaloco.learning.meta.condition_tasks import (
        MIN_CONDITION_SPREAD,
        condition_loss_weights,
    )

    targets = torch.randn(5000, 3, generator=torch.Generator().manual_seed(0))
    targets *= torch.tensor([1.0, 0.5, 0.01])
    weights = condition_loss_weights(targets)
    assert weights[0] == pytest.approx(1.0, rel=0.05)
    assert weights[1] == pytest.approx(4.0, rel=0.05)
    assert weights[2] == pytest.approx(MIN_CONDITION_SPREAD**-2)
