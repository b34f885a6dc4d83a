"""Tasks: a discriminated union (locomotion, navload, dribble, stepostone), each with its reward terms."""

from __future__ import annotations

from typing import Any, Callable, ClassVar, Literal

from pydantic import Field, field_validator

from hilma.spec.base import NonNegFloat, PositiveFloat, PositiveInt, Range, Spec, added_field, rng, tagged_union
from hilma.spec.limits import MAX_HISTORY
from hilma.spec.reward import RewardTerm, check_terms, merge_terms, term


def _locomotion_terms():
    from hilma.envs import locomotion_terms

    return locomotion_terms


def _navload_terms():
    from hilma.envs import navload_terms

    return navload_terms


class TaskWithTerms(Spec):
    """A task's `rewards:` override its default terms one by one, and name terms (with exactly their
    parameters) of the registry the env computes them with (None: the env is not built yet)."""

    terms_module: ClassVar[Callable[[], Any] | None] = None

    @field_validator("rewards", mode="before", check_fields=False)
    @classmethod
    def _merge_rewards(cls, v):
        return merge_terms(cls.model_fields["rewards"].default_factory(), v)

    @field_validator("rewards", check_fields=False)
    @classmethod
    def _check_rewards(cls, v):
        if cls.terms_module is not None:
            check_terms(v, cls.terms_module().REWARD_TERMS)
        return v


class LocomotionTask(TaskWithTerms):
    """The controller's task (paper Sec. IV-B): track CPG + Bezier swing-foot references and base commands."""

    kind: Literal["locomotion"] = "locomotion"
    episode_length_s: PositiveFloat = Field(default=80.0, description="4000 steps at 50 Hz (Sec. IV-C).")
    action_feedforward: Literal["none", "reference_ik"] = Field(
        default="reference_ik",
        description="[choice] Joint targets = IK of the reference feet + action_scale * action. The paper's "
        "policy outputs motor positions directly ('none'); the IK feedforward makes PPO learn the trot in "
        "CPU-hours instead of GPU-hours, and the policy still owns balance and tracking corrections.",
    )
    action_clip: PositiveFloat = 4.0
    rewards: dict[str, RewardTerm] = Field(
        default_factory=lambda: {
            # Dominant term: exp(-sigma_e * ||x_e - (xi_n + xi_r)||), mean over the four feet; stance
            # feet are compared with the point where they touched down (they should not move).
            "foot_tracking": term(2.0, sigma_per_m=15.0),
            # [choice] Base-command and yaw-position tracking; the paper names yaw tracking only.
            "base_velocity_tracking": term(0.5, sigma_m2_s2=0.25),
            "yaw_tracking": term(0.3, sigma_rad=0.3),
            "yaw_rate_tracking": term(0.3, sigma_rad2_s2=0.25),
            "ang_vel_xy": term(-0.05),
            "lin_vel_z": term(-1.0),
            # [choice] MEASURED.md: without height/orientation terms PPO learns a crouched gait.
            "orientation": term(-1.0),
            "base_height": term(-20.0, target_m=0.285),
            "action_rate": term(-0.005),
            "torques": term(-1e-5),
        }
    )
    terminations: dict[str, dict[str, float]] = Field(
        default_factory=lambda: {
            "base_contact": {},
            "tilt": {"max_rad": 1.0},
            "base_too_low": {"min_height_m": 0.12},
        }
    )

    terms_module = staticmethod(_locomotion_terms)

    @field_validator("terminations")
    @classmethod
    def _check_terminations(cls, v):
        check_terms(v, _locomotion_terms().TERMINATION_TERMS, "termination term")
        return v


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
        "success. False: the paper's layout exactly.",
    )
    end_on_success: bool = added_field(
        False,
        description="[choice] End an episode when the load reaches the goal disc, as a Table I attempt ends (and "
        "as an attempt on a real robot would). The end is a truncation: the task goes on past it, so learners "
        "bootstrap its value. False: episodes run to episode_length_s whatever the load does.",
    )
    rewards: dict[str, RewardTerm] = Field(
        default_factory=lambda: {
            "move_load": term(10.0),  # d_{k-1} - d_k, metres per planner step
            # exp(-sigma_load * d_robot_load). [choice] weight 0.5: at 0.1 the approach signal is lost under
            # DroQ's entropy bonus and the base planner learned ~3x slower (measured, BENCHMARKS.md).
            "close_load": term(0.5, sigma_per_m=1.0),
        }
    )

    terms_module = staticmethod(_navload_terms)


class DribbleTask(TaskWithTerms):
    """Dribble a ball at a commanded speed and direction (paper Sec. V; DribbleBot, FACTS.md section 4)."""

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


PlannerTask = tagged_union(NavLoadTask, DribbleTask, StepOStoneTask)
Task = tagged_union(LocomotionTask, NavLoadTask, DribbleTask, StepOStoneTask)
