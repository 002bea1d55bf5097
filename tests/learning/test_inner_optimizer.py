"""The inner optimiser: torch's Adam across resets, plain SGD."""

import pytest
import torch

from drake_metaloco.learning.meta.inner_optimizer import InnerOptimizer


@pytest.mark.parametrize("fused", [True, False])
def test_inner_adam_matches_torch_adam_across_resets(fused):
    generator = torch.Generator().manual_seed(1)
    tensors = [torch.randn(5, 3, generator=generator), torch.randn(3, generator=generator)]
    reference = [torch.nn.Parameter(tensor.clone()) for tensor in tensors]
    optimizer = InnerOptimizer("adam", [(tensors[:1], 1e-2), (tensors[1:], 3e-2)], fused=fused)
    for _ in range(2):
        optimizer.reset()
        groups = [{"params": reference[:1], "lr": 1e-2}, {"params": reference[1:], "lr": 3e-2}]
        torch_adam = torch.optim.Adam(groups)
        for _ in range(4):
            grads = [torch.randn(t.shape, generator=generator) for t in tensors]
            optimizer.step(grads)
            for parameter, grad in zip(reference, grads, strict=True):
                parameter.grad = grad.clone()
            torch_adam.step()
    for mine, theirs in zip(tensors, reference, strict=True):
        torch.testing.assert_close(mine, theirs.detach())


def test_inner_sgd_is_plain_gradient_descent():
    tensor = torch.ones(3)
    optimizer = InnerOptimizer("sgd", [([tensor], 0.5)])
    optimizer.step([torch.tensor([1.0, 2.0, 4.0])])
    torch.testing.assert_close(tensor, torch.tensor([0.5, 0.0, -1.0]))
