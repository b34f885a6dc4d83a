"""Reward and termination terms as data: a named function from a fixed registry, a weight, parameters."""

from __future__ import annotations

from pydantic import Field

from hilma.spec.base import Finite, Spec


class RewardTerm(Spec):
    """One reward term. Weights are per policy step (not multiplied by dt, unlike legged_gym)."""

    weight: Finite
    params: dict[str, Finite] = Field(default_factory=dict)


def term(weight: float, **params: float) -> RewardTerm:
    return RewardTerm(weight=weight, params=params)
