"""Torch's intra-op thread count for one block of work."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


@contextlib.contextmanager
def using_torch_threads(n: int | None) -> Iterator[None]:
    """Run the block on `n` torch threads, then restore the count it had; None: on the count it has."""
    old = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(old)
