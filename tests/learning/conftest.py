"""Shared settings for the learning tests: one torch thread, bounded hypothesis runs."""

import torch
from hypothesis import settings

torch.set_num_threads(1)

settings.register_profile("learning", max_examples=150, deadline=None, derandomize=True)
settings.load_profile("learning")
