"""What every task spec has: reward terms that override the defaults one by one, checked against its env."""

from __future__ import annotations

from hilma.spec.reward import WithRewardTerms


class TaskWithTerms(WithRewardTerms):
    """A task's `rewards:` override its default terms one by one, and name terms (with exactly their
    parameters) of the terms module its env computes them with (the task registry's entry for its kind)."""

    @classmethod
    def terms_module(cls):
        """The reward/termination terms module of this task's env, or None where the env is not built yet."""
        from hilma.registry import task_entry  # the registry imports the task models: resolve at call time

        return task_entry(cls.model_fields["kind"].default).terms()

    def observation_blocks(self) -> list[tuple[str, int]]:
        """The task's own planner observation blocks (after the task-independent ones, compile/spaces.py)."""
        raise NotImplementedError(f"task {self.model_fields['kind'].default!r} has no planner observation")

    def critic_blocks(self) -> list[tuple[str, int]]:
        """The task's privileged critic blocks (a PPO planner's critic with observation.privileged_critic)."""
        return []

    def world(self) -> str:
        """What the task adds to the MuJoCo world (for `hilma compile`)."""
        return ""
