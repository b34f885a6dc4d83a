"""What a policy sees: proprioceptive history, phase, privileged critic inputs, noise, depth images."""

from __future__ import annotations

from pydantic import Field

from hilma.spec.base import NonNegFloat, NonNegInt, PositiveFloat, PositiveInt, Spec
from hilma.spec.limits import MAX_HISTORY, MAX_IMAGE_PX


class DepthSpec(Spec):
    """Ego depth by ray casting (mj_multiRay), downsampled size from the paper (43 x 29)."""

    width_px: PositiveInt = Field(default=43, le=MAX_IMAGE_PX)
    height_px: PositiveInt = Field(default=29, le=MAX_IMAGE_PX)
    fovy_deg: PositiveFloat = 58.0
    fovx_deg: PositiveFloat = 87.0
    near_m: PositiveFloat = 0.1
    far_m: PositiveFloat = 3.0
    camera_pos_m: tuple[float, float, float] = (0.28, 0.0, 0.05)
    camera_pitch_down_deg: float = 40.0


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
    depth: DepthSpec | None = None
