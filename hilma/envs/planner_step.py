"""What every planner env does alike (paper Sec. V-A): map the task-independent action onto the frozen controller's
goal, run the controller over one swing phase, and build the task-independent observation."""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from tensordict import TensorDict

from hilma.envs.controller import ControllerEnv
from hilma.spec.gait import GaitSpec
from hilma.spec.residual import ResidualSpec


class GoalMap:
    """[-1, 1]^17 -> the controller's goal: Bezier points (N, 2, 7) of both diagonal pairs and the CPG command
    (N, 3), each mapped linearly onto its range (the residual's and the gait's), so clipped to it. `action_of` is
    its inverse."""

    def __init__(self, residual: ResidualSpec, gait: GaitSpec):
        self.res_low, self.res_high = np.asarray(residual.lows()), np.asarray(residual.highs())
        self.cmd_low, self.cmd_high = np.array(gait.command_lows()), np.array(gait.command_highs())

    def __call__(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        u = (a + 1.0) / 2.0
        pairs = self.res_low + u[:, :14].reshape(-1, 2, 7) * (self.res_high - self.res_low)
        cmd = self.cmd_low + u[:, 14:] * (self.cmd_high - self.cmd_low)
        return pairs, cmd

    def action_of(self, pairs: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """The (N, 17) action whose goal is (pairs (N, 2, 7), cmd (N, 3)); a goal outside the ranges raises (no
        action maps onto it)."""
        pairs, cmd = np.asarray(pairs, dtype=np.float64), np.asarray(cmd, dtype=np.float64)
        res_u = (pairs - self.res_low) / (self.res_high - self.res_low)
        cmd_u = (cmd - self.cmd_low) / (self.cmd_high - self.cmd_low)
        u = np.concatenate([res_u.reshape(len(pairs), 14), cmd_u], axis=1)
        if (u < -1e-9).any() or (u > 1.0 + 1e-9).any():
            raise ValueError("the goal lies outside the residual's or the gait's ranges")
        return 2.0 * u - 1.0


def run_swing_phase(ctrl: ControllerEnv, policy: Callable[[torch.Tensor], torch.Tensor], pairs: np.ndarray,
                    cmd: np.ndarray, max_ctrl_steps: int,
                    after_ctrl_step: Callable[[np.ndarray], None] | None = None) -> np.ndarray:
    """One planner step: the controller tracks the goal (pairs, cmd) until the next swing starts (at most
    max_ctrl_steps), the whole batch in one batched call per controller step (the gait clocks are shared, so every
    env's swing starts together). An env the controller resets (a fall) goes on with the planner's goal.
    `after_ctrl_step(live)`, after every controller step: live = the envs that have not fallen in this planner
    step. Returns which envs fell (their new episode has begun)."""
    ctrl.set_goals(pairs, cmd)
    fell = np.zeros(ctrl.num_envs, dtype=bool)
    start_swing = ctrl.is_swing.copy()
    obs = ctrl.get_observations()
    for k in range(max_ctrl_steps):
        with torch.inference_mode():
            act = policy(obs["policy"])
        obs, _, done, extras = ctrl.step(act)
        done = done.numpy().astype(bool)
        if done.any():
            ctrl.set_goals(pairs, cmd)  # a controller auto-reset resampled goals: keep the planner's
            obs = ctrl.get_observations()  # the step's observation holds the resampled ones
        time_outs = extras["time_outs"].numpy().astype(bool)
        live = ~fell & ~(done & ~time_outs)
        fell |= done & ~time_outs
        if after_ctrl_step is not None:
            after_ctrl_step(live)
        new_swing = (ctrl.is_swing & ~start_swing).any(axis=1)
        if k > 0 and new_swing.all():
            break
        start_swing = ctrl.is_swing.copy()
    return fell


def common_observation(ctrl: ControllerEnv, rpy: np.ndarray, phase: bool) -> list[np.ndarray]:
    """The task-independent planner blocks (hilma.compile.spaces.planner_common_blocks): attitude, angular velocity,
    and the gait phase as (sin, cos)."""
    parts = [rpy, ctrl.ang_vel]
    if phase:
        parts.append(np.stack([np.sin(ctrl.phi), np.cos(ctrl.phi)], axis=1))
    return parts


class PPOPlannerEnv:
    """rsl-rl's VecEnv interface of a PPO planner env (Dribble, StepOStone), over the env's own `advance(action)`
    -> (reward, terminated, truncated, info with "log"), its `observe()` (the "policy" group), `extra_groups()`
    (more groups, e.g. a depth image) and `critic_observation()` (the "privileged" group, if the spec asks).
    `steps` (N,) counts planner steps; `_steps_view` is its torch view (rsl-rl's episode_length_buf)."""

    def extra_groups(self) -> dict[str, np.ndarray]:
        return {}

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """(N,) planner steps since each env's episode began (a torch view of the env's own counter)."""
        return self._steps_view

    @episode_length_buf.setter
    def episode_length_buf(self, value) -> None:
        # rsl-rl assigns random lengths at the start of training (init_at_random_ep_len).
        self.steps[:] = torch.as_tensor(value).detach().cpu().numpy()

    def get_observations(self) -> TensorDict:
        groups = {"policy": self.observe(), **self.extra_groups()}
        if self.observation.privileged_critic:
            groups["privileged"] = self.critic_observation()
        return TensorDict({k: torch.from_numpy(v) for k, v in groups.items()}, batch_size=[self.num_envs])

    def step(self, actions: torch.Tensor):
        """rsl-rl's step: (observations, rewards, dones, extras with time_outs and the episode log)."""
        reward, terminated, truncated, info = self.advance(actions.detach().cpu().numpy())
        done = terminated | truncated
        self.extras = {"time_outs": torch.from_numpy(truncated), "log": info["log"]}
        return (self.get_observations(), torch.from_numpy(reward.astype(np.float32)),
                torch.from_numpy(done.astype(np.int64)), self.extras)

    def reward_rates(self, ids: np.ndarray) -> dict[str, torch.Tensor]:
        """Per-term reward per second of the episodes `ids` ending now (rsl-rl's extras["log"]), from `_sums`
        (terms x envs, summed over each episode)."""
        dur = np.maximum(self.elapsed_s[ids], self.dt_ctrl)
        return {f"Episode_Reward/{name}": torch.tensor(float(np.mean(self._sums[k, ids] / dur)))
                for k, name in enumerate(self.task.rewards)}
