"""The StepOStone task: walk over scattered wood blocks without touching them (paper Sec. V, VI-C)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from hilma.spec.base import NonNegFloat, PositiveFloat, PositiveInt, Range, rng
from hilma.spec.reward import RewardTerm, term
from hilma.spec.tasks.base import TaskWithTerms


class StepOStoneTask(TaskWithTerms):
    """Walk over scattered wood blocks without touching them (paper Sec. V, VI-C)."""

    kind: Literal["stepostone"] = "stepostone"
    episode_length_s: PositiveFloat = 20.0
    stone_width_m: Range = rng(0.03, 0.05)
    stone_height_m: Range = rng(0.05, 0.10)
    stone_length_m: Range = rng(0.2, 0.5)
    num_stones: PositiveInt = Field(default=20, le=1_000)  # bodies in one MuJoCo scene
    course_length_m: PositiveFloat = 5.0
    forward_speed_m_s: NonNegFloat = 0.4
    rewards: dict[str, RewardTerm] = Field(
        default_factory=lambda: {
            "no_leg_contact": term(0.7),  # 0 if any leg/calf touches a stone, else 1
            "no_stepping": term(0.3),  # 0 if any foot steps on a stone, else 1
        }
    )

    def observation_blocks(self) -> list[tuple[str, int]]:
        return [("command", 3)]

    def world(self) -> str:
        return f"stones:{self.num_stones}"
