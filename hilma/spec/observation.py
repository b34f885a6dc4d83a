"""What a policy sees: proprioceptive history, phase, privileged critic inputs, noise, depth images."""

from __future__ import annotations

from pydantic import Field

from hilma.spec.base import NonNegFloat, NonNegInt, Spec
from hilma.spec.limits import MAX_HISTORY
from hilma.spec.sensors import DepthCameraSpec


class NoiseSpec(Spec):
    """Uniform observation noise half-widths [choice]."""

    attitude_rad: NonNegFloat = 0.02
    ang_vel_rad_s: NonNegFloat = 0.1
    joint_pos_rad: NonNegFloat = 0.01
    joint_vel_rad_s: NonNegFloat = 0.5


class ObservationSpec(Spec):
    """Observation layout. Task-specific parts (load, ball, goal) are fixed by the task kind."""

    history_steps: NonNegInt = Field(
        default=4, le=MAX_HISTORY, description="Past steps kept: (o_k..o_{k-H}, a_{k-1}..a_{k-H}) (Sec. IV-B2)."
    )
    phase: bool = True
    privileged_critic: bool = Field(
        default=True,
        description="[choice] The critic also sees simulator state (base velocity, height, feet, contacts).",
    )
    noise: NoiseSpec = NoiseSpec()
    depth: DepthCameraSpec | None = Field(
        default=None, description="An egocentric depth camera (StepOStone): its image is the observation's `depth` "
        "group. [choice] null for a StepOStone planner is the paper-silent state-only ablation (an MLP planner).")
