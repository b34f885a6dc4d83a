"""SubprocEnv: an env stepped in a child process returns what it would in process, and fails loudly."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
import torch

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

    def state_dict(self):
        return {"t": torch.from_numpy(self.t.copy())}

    def load_state_dict(self, state):
        if state["t"].shape != self.t.shape:
            raise ValueError(f"a state of {state['t'].shape[0]} envs")
        self.t[:] = state["t"].numpy()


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


def test_child_env_state_round_trips_and_a_wrong_one_is_refused():
    with SubprocEnv(CountingEnv, num_envs=2) as env, SubprocEnv(CountingEnv, num_envs=2) as other:
        env.reset(), other.reset()
        env.step(np.zeros((2, 2)))
        state = env.get_state()
        assert torch.equal(state["t"], torch.ones(2, dtype=torch.float64))
        other.set_state(state)
        assert other.step(np.zeros((2, 2)))[0].tolist() == env.step(np.zeros((2, 2)))[0].tolist() == [[2.0], [2.0]]
        with pytest.raises(ValueError, match="a state of 3 envs"):
            other.set_state({"t": torch.zeros(3, dtype=torch.float64)})
        assert other.step(np.zeros((2, 2)))[0].tolist() == [[3.0], [3.0]]  # the child goes on as it was
