"""SubprocEnv: an env stepped in a child process returns what it would in process, and fails loudly."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from hilma.envs.subproc import EnvWorkerError, SubprocEnv


class CountingEnv:
    """A tiny deterministic env: obs = step count per env, reward = sum of the action."""

    def __init__(self, num_envs: int):
        self.num_envs, self.obs_dim, self.act_dim = num_envs, 1, 2
        self.t = np.zeros(num_envs)

    def reset(self):
        self.t[:] = 0
        return self.t[:, None].copy()

    def step(self, action):
        self.t += 1
        return self.t[:, None].copy(), action.sum(axis=1), self.t >= 3, np.zeros(self.num_envs, bool), {"t": self.t}

    def close(self):
        self.t[:] = -1  # closed


def failing_env(num_envs: int):
    raise ValueError(f"no env with {num_envs} envs")


def test_child_steps_like_the_env_in_process():
    local = CountingEnv(3)
    with SubprocEnv(CountingEnv, num_envs=3) as env:
        assert (env.num_envs, env.obs_dim, env.act_dim) == (3, 1, 2)
        np.testing.assert_array_equal(env.reset(), local.reset())
        for k in range(4):
            a = np.full((3, 2), float(k))
            env.step_async(a)
            got, want = env.step_wait(), local.step(a)
            for g, w in zip(got[:4], want[:4]):
                np.testing.assert_array_equal(g, w)


def test_child_errors_and_deaths_are_reported():
    with pytest.raises(EnvWorkerError, match="ValueError: no env with 2 envs"):
        SubprocEnv(failing_env, num_envs=2)
    env = SubprocEnv(CountingEnv, num_envs=1)
    os.kill(env._proc.pid, signal.SIGKILL)
    env._proc.join(10)
    with pytest.raises(EnvWorkerError, match="died"):
        env.step(np.zeros((1, 2)))
    env.close()
