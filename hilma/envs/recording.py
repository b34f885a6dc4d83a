"""Record what an evaluation's video shows: each chosen env's qpos at the controller rate through its attempt."""

from __future__ import annotations

from typing import Iterable

import numpy as np


class AttemptRecorder:
    """Per chosen env, the qpos rows of its attempt: the start state, then one row per controller step while the
    env is live (a fall's step is left out: the controller has already reset that robot), until end(env).
    A protocol env calls record() after every controller step; the protocol calls end() when an attempt ends."""

    def __init__(self, qpos0: np.ndarray, envs: Iterable[int], extra0: np.ndarray | None = None):
        self.rows: dict[int, list[np.ndarray]] = {int(i): [qpos0[i].copy()] for i in envs}
        # a task's own per-row values beside qpos (Dribble: the command in force), if it gives extra0
        self.extras: dict[int, list[np.ndarray]] | None = (
            None if extra0 is None else {i: [np.array(extra0[i], dtype=np.float64)] for i in self.rows})
        self.open = set(self.rows)

    def record(self, qpos: np.ndarray, live: np.ndarray, extra: np.ndarray | None = None) -> None:
        for i in self.open:
            if live[i]:
                self.rows[i].append(qpos[i].copy())
                if self.extras is not None:
                    self.extras[i].append(np.array(extra[i], dtype=np.float64))

    def end(self, env: int) -> None:
        self.open.discard(int(env))

    def qpos(self, env: int) -> np.ndarray:
        """(T, nq): the recorded rows of `env`'s attempt."""
        return np.asarray(self.rows[env])

    def extra(self, env: int) -> np.ndarray:
        """(T, k): the task's values recorded beside each row."""
        return np.asarray(self.extras[env])
