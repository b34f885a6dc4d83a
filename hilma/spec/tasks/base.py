"""What every task spec has: reward terms that override the defaults one by one, checked against its env."""

from __future__ import annotations

from pydantic import field_validator

from hilma.spec.base import Spec
from hilma.spec.reward import check_terms, merge_terms


class TaskWithTerms(Spec):
    """A task's `rewards:` override its default terms one by one, and name terms (with exactly their
    parameters) of the terms module its env computes them with (the task registry's entry for its kind)."""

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
        """The reward/termination terms module of this task's env, or None where the env is not built yet."""
        from hilma.registry import task_entry  # the registry imports the task models: resolve at call time

        return task_entry(cls.model_fields["kind"].default).terms()

    def observation_blocks(self) -> list[tuple[str, int]]:
        """The task's own planner observation blocks (after the task-independent ones, compile/spaces.py)."""
        raise NotImplementedError(f"task {self.model_fields['kind'].default!r} has no planner observation")

    def world(self) -> str:
        """What the task adds to the MuJoCo world (for `hilma compile`)."""
        return ""
