"""Reward and termination terms as data: a named function from a fixed registry, a weight, parameters."""

from __future__ import annotations

import inspect
from typing import Any, Callable

from pydantic import Field, field_validator

from hilma.errors import choices, did_you_mean
from hilma.spec.base import Finite, Spec


class RewardTerm(Spec):
    """One reward term. Weights are per policy step (not multiplied by dt, unlike legged_gym)."""

    weight: Finite
    params: dict[str, Finite] = Field(default_factory=dict)


def term(weight: float, **params: float) -> RewardTerm:
    return RewardTerm(weight=weight, params=params)


def merge_terms(defaults: dict[str, RewardTerm], given: Any) -> Any:
    """A spec's `rewards:` overrides the default terms one by one: `close_load: {weight: 0.5}` changes that
    weight and keeps the term's parameters and every other term. Weight 0 switches a term off."""
    if not isinstance(given, dict):
        return given  # pydantic reports the type error
    out: dict[str, Any] = {k: v.model_dump() for k, v in defaults.items()}
    for name, t in given.items():
        if isinstance(t, dict) and name in out:
            params = t.get("params")
            out[name] = {**out[name], **t,
                         "params": {**out[name]["params"], **params} if isinstance(params, dict) else
                         (out[name]["params"] if params is None else params)}
        elif isinstance(t, RewardTerm) and name in out:
            out[name] = t.model_dump()
        else:
            out[name] = t
    return out


def check_terms(terms: dict[str, Any], registry: dict[str, Callable[..., Any]], what: str = "reward term") -> None:
    """Every term names a function of `registry` and gives exactly the parameters it takes (after the state)."""
    problems = []
    for name, t in terms.items():
        fn = registry.get(name)
        if fn is None:
            problems.append(f"{name}: unknown {what}{choices(name, sorted(registry), 'known')}")
            continue
        params = t.params if isinstance(t, RewardTerm) else t
        sig = list(inspect.signature(fn).parameters.values())[1:]
        required = {p.name for p in sig if p.default is inspect.Parameter.empty}
        missing, unknown = sorted(required - set(params)), sorted(set(params) - {p.name for p in sig})
        if missing:
            problems.append(f"{name}: missing parameter(s) {', '.join(missing)}")
        if unknown:
            problems.append(f"{name}: unknown parameter(s) {', '.join(unknown)} "
                            f"(takes: {', '.join(p.name for p in sig) or 'none'})"
                            + "".join(did_you_mean(u, [p.name for p in sig]) for u in unknown))
    if problems:
        raise ValueError("; ".join(problems))


class WithRewardTerms(Spec):
    """A spec with `rewards:` that override its default terms one by one and name terms (with exactly their
    parameters) of the terms module `terms_module()` returns (None: its env is not built yet)."""

    @field_validator("rewards", mode="before", check_fields=False)
    @classmethod
    def _merge_rewards(cls, v):
        return merge_terms(cls.model_fields["rewards"].default_factory(), v)

    @field_validator("rewards", check_fields=False)
    @classmethod
    def _check_rewards(cls, v):
        terms = cls.terms_module()
        if terms is not None:
            check_terms(v, terms.REWARD_TERMS)
        return v

    @classmethod
    def terms_module(cls):
        return None
