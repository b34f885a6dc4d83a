"""The controller's task: track swing-foot references and base commands (paper Sec. IV)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from hilma.spec.base import PositiveFloat
from hilma.spec.reward import RewardTerm, check_terms, term
from hilma.spec.tasks.base import TaskWithTerms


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
            # [choice] Without height/orientation terms PPO learns a crouched gait (docs/measured.md#learners).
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


    @field_validator("terminations")
    @classmethod
    def _check_terminations(cls, v):
        check_terms(v, cls.terms_module().TERMINATION_TERMS, "termination term")
        return v
