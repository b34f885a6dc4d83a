"""How much compute a job may spend: envs, iterations or env steps, checkpoint cadence, wall limit."""

from __future__ import annotations

from pydantic import Field

from hilma.spec.base import PositiveFloat, PositiveInt, Spec
from hilma.spec.limits import MAX_ITERATIONS, EnvCount, EnvSteps, Episodes


class Budget(Spec):
    num_envs: EnvCount = 256
    iterations: PositiveInt | None = Field(default=None, le=MAX_ITERATIONS, description="On-policy (PPO) iterations.")
    env_steps: EnvSteps | None = Field(default=None, description="Off-policy env (planner) steps.")
    checkpoint_every: PositiveInt = Field(default=50, description="Iterations or env steps between checkpoints.")
    max_wall_s: PositiveFloat | None = Field(default=None, description="Stop (with a checkpoint) after this long.")
    eval_episodes: Episodes = 4
