"""Task and dynamics randomization (paper Sec. IV-B; ranges [choice] in the spirit of GenLoco Table 3)."""

from __future__ import annotations

from pydantic import Field, model_validator

from hilma.spec.base import NonNegFloat, PositiveFloat, Range, Spec, added_field, rng


class DynamicsRandomization(Spec):
    """Per-env physics changes, drawn at every reset."""

    enabled: bool = True
    kp_scale: Range = rng(0.85, 1.15)
    kd_scale: Range = rng(0.85, 1.15)
    friction: Range = rng(0.5, 1.25)
    base_mass_add_kg: Range = rng(-1.0, 1.0)
    push_interval_s: PositiveFloat = 8.0
    push_max_vel_m_s: NonNegFloat = 0.5
    latency_s: Range = added_field(
        rng(0.0, 0.0),
        description="[choice] Action latency per env, drawn at reset and rounded to physics steps (at most one "
        "policy step): joint targets reach the actuators this late. The paper randomises no latency (default "
        "none). Measured for the NavLoad base planner with 0-20 ms: it stopped falling on gazebo-like, and "
        "learned the task more slowly (BENCHMARKS.md, \"Training-sim randomization for the base planner\").",
    )

    @model_validator(mode="after")
    def _latency_non_negative(self):
        if self.latency_s.low < 0:
            raise ValueError("latency_s must be >= 0")
        return self


class TaskRandomization(Spec):
    """Goals (Bezier points + CPG commands) resampled uniformly from the residual/gait ranges."""

    resample_interval_s: PositiveFloat = Field(default=10.0, description="Paper: every 10 s.")
    zero_residual_prob: float = Field(default=0.2, ge=0, le=1, description="[choice] plain-CPG goals.")
    zero_command_prob: float = Field(default=0.1, ge=0, le=1, description="[choice] trot in place.")


class RandomizationSpec(Spec):
    dynamics: DynamicsRandomization = DynamicsRandomization()
    task: TaskRandomization = TaskRandomization()
