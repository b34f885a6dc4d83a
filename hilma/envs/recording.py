"""Record what an evaluation's video shows: each chosen env's qpos at the controller rate through its attempt."""

from __future__ import annotations

from typing import Iterable

import numpy as np


class AttemptRecorder:
    """Per chosen env, the qpos rows of its attempt: the start state, then one row per controller step while the
    env is live (a fall's step is left out: the controller has already reset that robot), until end(env).
    A protocol env calls record() after every controller step; the protocol calls end() when an attempt ends."""

    def __init__(self, qpos0: np.ndarray, envs: Iterable[int]):
        self.rows: dict[int, list[np.ndarray]] = {int(i): [qpos0[i].copy()] for i in envs}
        self.open = set(self.rows)

    def record(self, qpos: np.ndarray, live: np.ndarray) -> None:
        for i in self.open:
            if live[i]:
                self.rows[i].append(qpos[i].copy())

    def end(self, env: int) -> None:
        self.open.discard(int(env))

    def qpos(self, env: int) -> np.ndarray:
        """(T, nq): the recorded rows of `env`'s attempt."""
        return np.asarray(self.rows[env])
