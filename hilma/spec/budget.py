"""How much compute a job may spend: envs, iterations or env steps, checkpoint cadence, wall limit."""

from __future__ import annotations

from pydantic import Field

from hilma.spec.base import PositiveFloat, PositiveInt, Spec


class Budget(Spec):
    num_envs: PositiveInt = 256
    iterations: PositiveInt | None = Field(default=None, description="On-policy (PPO) iterations.")
    env_steps: PositiveInt | None = Field(default=None, description="Off-policy env (planner) steps.")
    checkpoint_every: PositiveInt = Field(default=50, description="Iterations or env steps between checkpoints.")
    max_wall_s: PositiveFloat | None = Field(default=None, description="Stop (with a checkpoint) after this long.")
    eval_episodes: PositiveInt = 4
