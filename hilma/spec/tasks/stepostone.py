"""The StepOStone task: walk over scattered wood blocks without touching them (paper Sec. V, VI-C)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from hilma.spec.base import NonNegFloat, PositiveFloat, PositiveInt, Range, rng
from hilma.spec.reward import RewardTerm, term
from hilma.spec.tasks.base import TaskWithTerms


CRITIC_STONES = 3  # stones ahead the privileged critic sees


class StepOStoneTask(TaskWithTerms):
    """Walk over scattered wood blocks without touching them (paper Sec. V, VI-C)."""

    kind: Literal["stepostone"] = "stepostone"
    episode_length_s: PositiveFloat = 20.0
    stone_width_m: Range = rng(0.03, 0.05)
    stone_height_m: Range = rng(0.05, 0.10)
    stone_length_m: Range = Field(
        default=rng(0.05, 0.10), description="[choice] Each block's length across the course: small blocks, as the "
        "paper's \"small cluttered stones\" (Fig. 2). ViNL's 0.2-0.5 m bars lay across both feet's tracks, and a "
        "one-swing lookahead over 31 of the residual's Bezier choices (the best a planner could do swing by swing) "
        "still touched 98% of them (BENCHMARKS.md, \"StepOStone planners\").")
    num_stones: PositiveInt = Field(default=24, le=1_000, description="Static stone geoms in each env's scene.")
    first_stone_m: PositiveFloat = Field(default=0.6, description="Course start to the first stone, along the "
                                         "robot's heading (the robot starts beside no stone).")
    stone_spacing_m: Range = Field(default=rng(0.22, 0.32), description="[choice] Gap between successive stones "
                                   "along the course: 24 stones over ~6 m, so a 20 s trial at 0.4 m/s meets >= 20 "
                                   "(the paper's trials passed 19-22).")
    lateral_offset_m: Range = Field(default=rng(-0.2, 0.2), description="[choice] Stone centre off the course's "
                                    "line (left positive): across the robot's path, its feet 0.13 m either side of "
                                    "the base. Blocks between the feet's tracks pass under the trunk untouched: the "
                                    "nominal gait avoids ~43% of such a course, the floor a planner is measured "
                                    "against (and the state-only ablation beside it).")
    yaw_jitter_deg: NonNegFloat = Field(default=15.0, le=90, description="Stones lie across the course, turned by "
                                        "up to this much either way.")
    course_length_m: PositiveFloat = 8.0
    course_half_width_m: PositiveFloat = Field(
        default=0.15, description="[choice] The base this far off the course's line ends the episode (terminated: "
        "the robot left the course; an evaluation trial ends there, with the stones met so far). Without it both "
        "planners, the state-only one too, learnt to walk round the stones, which avoided all of them. 0.15 m: the "
        "feet (0.13 m either side of the base) still cross every stone's span about the line, with room for the "
        "controller's drift.")
    forward_speed_m_s: NonNegFloat = 0.4
    forward_speed_fixed: bool = Field(
        default=True, description="[choice] The CPG command's forward speed is forward_speed_m_s whatever the planner "
        "outputs (its Bezier points stay its own, and its lateral speed and yaw rate unless course_steering sets "
        "them): the paper's trials walk at the commanded speed. A planner free to slow down learnt to stand before "
        "the first stone, where no stone is touched and the course is never left (BENCHMARKS.md, \"StepOStone "
        "planners\").")
    course_steering: bool = Field(
        default=True, description="[choice] The CPG command's lateral speed and yaw rate hold the course's line (an "
        "operator's joystick: -steering_gain_lateral x the offset across it, steering_gain_yaw x the heading error), "
        "and the planner sets the swing feet (its Bezier points) alone, as the paper's robot \"sidesteps obstacles by "
        "adjusting its swing legs\". A planner that also steered left the 0.15 m course in ~90% of its episodes "
        "after 50 iterations, ~7 s in (BENCHMARKS.md, \"StepOStone planners\").")
    steering_gain_lateral: PositiveFloat = Field(default=2.0, le=20, description="[choice] Lateral speed per metre "
                                                 "off the line, 1/s: 0.1 m off -> 0.2 m/s back.")
    steering_gain_yaw: PositiveFloat = Field(default=2.0, le=20, description="[choice] Yaw rate per radian of "
                                             "heading error, 1/s.")
    knock_down_hit_stones: bool = Field(
        default=True, description="[choice] A stone the robot touches or steps on is knocked down: counted as hit "
        "once and taken off the course, as the paper's light wood blocks fell (Table II counts stones fell). A "
        "static stone stopped the robot instead: with the residual's highest swing the toes still caught the "
        "blocks, and the robot slid along them off the course (BENCHMARKS.md, \"StepOStone planners\").")
    rewards: dict[str, RewardTerm] = Field(
        default_factory=lambda: {
            "no_leg_contact": term(0.7),  # 0 if any leg/calf touches a stone, else 1
            "no_stepping": term(0.3),  # 0 if any foot steps on a stone, else 1
            # [choice] Progress along the course at the commanded speed (1 when walked): the paper's two terms
            # alone pay a robot that stands still.
            "progress": term(1.0),
        }
    )

    def observation_blocks(self) -> list[tuple[str, int]]:
        """After the task-independent block (attitude, angular velocity, phase): the command (forward speed, sin
        and cos of the course's direction in the robot's heading frame), the base's offset across the course line
        and its planar velocity in the heading frame. [choice] The velocity is the controller env's own readout of
        the base (what the robot's state estimator reports); the stones are seen only in the depth group."""
        return [("command", 3), ("course_offset", 1), ("base_lin_vel", 2)]

    def critic_blocks(self) -> list[tuple[str, int]]:
        """[choice] The privileged critic sees the next CRITIC_STONES stones ahead of the hind feet (along and
        across the course from the base, and each one's half extent along it; zeros past the course's end) and
        the base height: what the depth image shows, exactly."""
        return [("next_stones", 3 * CRITIC_STONES), ("base_height", 1)]

    def world(self) -> str:
        return f"stones:{self.num_stones}"
