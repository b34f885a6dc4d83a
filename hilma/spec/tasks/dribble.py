"""The Dribble task: dribble a ball at a commanded speed and direction (paper Sec. V)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from hilma.spec.base import PositiveFloat, PositiveInt, Range, rng
from hilma.spec.limits import MAX_HISTORY
from hilma.spec.reward import RewardTerm, term
from hilma.spec.tasks.base import TaskWithTerms


class DribbleTask(TaskWithTerms):
    """Dribble a ball at a commanded speed and direction (paper Sec. V; DribbleBot, docs/facts.md#dribble)."""

    kind: Literal["dribble"] = "dribble"
    episode_length_s: PositiveFloat = 40.0
    ball_radius_m: PositiveFloat = 0.0889
    ball_mass_kg: PositiveFloat = 0.318
    ball_mass_scale: Range = rng(0.5, 0.8)
    drag_coefficient: Range = rng(0.1, 0.8)
    speed_m_s: Range = rng(0.0, 1.0)
    angle_rad: Range = rng(-3.14159, 3.14159)
    command_resample_s: PositiveFloat = 7.0
    position_history_steps: PositiveInt = Field(default=4, le=MAX_HISTORY)
    rewards: dict[str, RewardTerm] = Field(
        default_factory=lambda: {
            "ball_speed": term(1.0),
            "ball_angle": term(1.0),
            "close_ball": term(0.5, sigma_per_m=2.0),
        }
    )

    def observation_blocks(self) -> list[tuple[str, int]]:
        h = self.position_history_steps
        return [("ball_rel_pos_history", 2 * h), ("robot_pos_history", 2 * h), ("heading_sin_cos", 2),
                ("ball_command", 2)]

    def world(self) -> str:
        return "ball"
