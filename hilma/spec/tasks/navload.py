"""The NavLoad task: push a load into a goal disc (paper Sec. V-A)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from hilma.spec.base import FieldPathError, NonNegInt, PositiveFloat, Range, added_field, rng
from hilma.spec.limits import MAX_HISTORY
from hilma.spec.reward import RewardTerm, term
from hilma.spec.tasks.base import TaskWithTerms


class NavLoadTask(TaskWithTerms):
    """Push a load (a box) into a goal disc (paper Sec. V-A)."""

    kind: Literal["navload"] = "navload"
    episode_length_s: PositiveFloat = 30.0
    # [choice] "A small yet relatively heavy box" pushed with the front legs (Sec. III): 15 cm tall, so the
    # trunk (its underside ~0.23 m up) clears it. A 25 cm box meets the trunk's lower edge and the robot
    # climbs onto it and falls at any walking speed (measured with the shipped controller).
    load_size_m: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.25, 0.25, 0.15)
    load_mass_kg: PositiveFloat = 1.5
    load_friction: PositiveFloat = 0.5
    robot_start_behind_load_m: PositiveFloat = 1.0
    goal_distance_m: Range = rng(0.8, 1.2)
    success_radius_m: PositiveFloat = 0.6
    robot_frame_obs: bool = Field(
        default=True,
        description="[choice] Besides the paper's global-frame positions, observe load - robot and goal - load "
        "rotated into the robot's heading frame (the same information; the commands are in that frame, and a "
        "small MLP learns the rotation slowly). Measured with the shipped budget: 75% vs 25% training-sim "
        "success (BENCHMARKS.md, \"How the NavLoad budget was chosen\"). False: the paper's layout exactly.",
    )
    end_on_success: bool = added_field(
        False,
        description="[choice] End an episode when the load reaches the goal disc, as a Table I attempt ends (and "
        "as an attempt on a real robot would). The end is a truncation: the task goes on past it, so learners "
        "bootstrap its value. False: episodes run to episode_length_s whatever the load does.",
    )
    end_at_rest: bool = added_field(
        False,
        description="[choice] End training episodes as evaluation attempts end: terminated once the load, having "
        "entered the success disc, has been at rest (below 0.02 m/s for 1 s). A planner that pauses beside the "
        "load then loses the progress it would have made after the pause, so its return pays for pushing on to the "
        "centre without stopping; where it leaves the load is paid by the `rest_at_goal` term. False: episodes run "
        "to episode_length_s (the load may rest and be pushed again, which an attempt does not allow).",
    )
    load_history_steps: Annotated[NonNegInt, Field(le=MAX_HISTORY)] = added_field(
        0,
        description="[choice] Also observe where the load was seen at the last H planner steps, relative to where "
        "it is seen now, in the robot's heading frame (newest first): without it nothing a planner observes says "
        "whether a load that slides after a push is still moving, and a noisy tag is seen once per step. 0: the "
        "paper's observation (no history). A planner's observation only; the baselines do not take it.",
    )
    load_floor_friction: Range | None = added_field(
        None,
        description="[choice] The load-floor contact's sliding friction in the training sim, drawn per episode from "
        "this range (an explicit contact pair): with the floor's 1.0 a load stops the moment it is not pushed, so a "
        "planner never meets the load that slides on after a push (real-like's 0.35). None: the larger of the load's "
        "and the floor's frictions, as before. Training only; suites set their own.",
    )
    rewards: dict[str, RewardTerm] = Field(
        default_factory=lambda: {
            "move_load": term(10.0),  # d_{k-1} - d_k, metres per planner step
            # exp(-sigma_load * d_robot_load). [choice] weight 0.5: at 0.1 the approach signal is lost under
            # DroQ's entropy bonus and the base planner learned ~3x slower (BENCHMARKS.md, "How the NavLoad
            # budget was chosen").
            "close_load": term(0.5, sigma_per_m=1.0),
        }
    )

    @model_validator(mode="after")
    def _rest_at_goal_needs_an_end_at_rest(self):
        if "rest_at_goal" in self.rewards and self.rewards["rest_at_goal"].weight != 0 and not self.end_at_rest:
            raise FieldPathError(("rewards", "rest_at_goal"), "paid when an episode ends at rest: set end_at_rest: "
                                 "true")
        return self

    @model_validator(mode="after")
    def _load_floor_friction_positive(self):
        if self.load_floor_friction is not None and self.load_floor_friction.low <= 0:
            raise FieldPathError(("load_floor_friction",), "a sliding friction must be > 0")
        return self

    def observation_blocks(self) -> list[tuple[str, int]]:
        # Global frame, no history (Sec. V-A3): robot pose (x, y, sin yaw, cos yaw), load xy, goal xy.
        blocks = [("robot_pose", 4), ("load_pos", 2), ("goal_pos", 2)]
        if self.robot_frame_obs:  # the same positions, rotated into the robot's heading frame
            blocks += [("load_minus_robot_heading_frame", 2), ("goal_minus_load_heading_frame", 2)]
        if self.load_history_steps:
            blocks.append(("load_motion_heading_frame", 2 * self.load_history_steps))
        return blocks

    def world(self) -> str:
        return "load:box"
