"""Random streams of their own, one per env: what an evaluation protocol's envs draw from, so that one attempt's
falls, restarts and ends never shift another attempt's random numbers (docs/adding-a-task.md)."""

from __future__ import annotations

from typing import Sequence

import numpy as np


class PerEnvStreams:
    """One numpy generator per env, env i's seeded by (seed, stream, i); `stream` tells apart the streams of one
    env (the controller env's from a task's own), so two users of the same seed never draw the same numbers.

    Every draw is for the envs `ids` in their order, each from its own generator."""

    def __init__(self, seed: int, stream: int, num_envs: int):
        self.rngs = [np.random.default_rng([seed, stream, i]) for i in range(num_envs)]

    def uniform(self, ids: Sequence[int], low, high, shape: tuple[int, ...] = ()) -> np.ndarray:
        """(len(ids), *shape) uniform draws in [low, high) (arrays broadcast over `shape`)."""
        return np.array([self.rngs[i].uniform(low, high, size=shape) for i in ids]).reshape(len(ids), *shape)

    def random(self, ids: Sequence[int]) -> np.ndarray:
        """(len(ids),) uniform draws in [0, 1)."""
        return np.array([self.rngs[i].random() for i in ids])

    def normal(self, ids: Sequence[int], shape: tuple[int, ...] = ()) -> np.ndarray:
        """(len(ids), *shape) standard normal draws."""
        return np.array([self.rngs[i].normal(size=shape) for i in ids]).reshape(len(ids), *shape)

    def rng(self, i: int) -> np.random.Generator:
        """Env i's generator, for an API that takes one (a depth camera's noise)."""
        return self.rngs[i]
