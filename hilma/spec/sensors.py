"""Exteroceptive sensors a task observes: the egocentric depth camera of StepOStone (paper Sec. V-B, VI-C)."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from hilma.spec.base import Finite, NonNegFloat, PositiveFloat, Probability, Spec

Degrees = Annotated[float, Field(gt=0, lt=180)]


class DepthCameraSpec(Spec):
    """A pinhole depth camera fixed to the trunk, read by ray casting (`mujoco.mj_multiRay`), not rendering.

    Rays: pixel (i, j), row 0 at the top, looks along u = (2(i + 0.5)/W - 1) tan(fovx/2), v = (1 - 2(j + 0.5)/H)
    tan(fovy/2) in a camera frame that looks along -Z with +X right and +Y up (MuJoCo's camera convention); the
    returned distance along (u, v, -1) is the planar z-depth a depth camera reports (docs/facts.md#depth)."""

    width: int = Field(default=43, gt=0, le=640, description="Pixels across: the paper's 43 x 29 (Sec. VI-C).")
    height: int = Field(default=29, gt=0, le=480, description="Pixels down.")
    fovx_deg: Degrees = Field(default=87.0, description="A RealSense D435's depth field of view, horizontal.")
    fovy_deg: Degrees = Field(default=58.0, description="... and vertical.")
    mount_pos_m: tuple[Finite, Finite, Finite] = Field(
        default=(0.28, 0.0, 0.05), description="[choice] Camera origin in the trunk frame: the Go1's head, where "
        "its face camera sits (0.2785 m ahead of the base).")
    pitch_down_deg: Annotated[float, Field(ge=0, le=90)] = Field(
        default=40.0, description="[choice] Pitched down so the ground from ~0.2 m to ~1.5 m ahead of the head is "
        "in view: the stones the next swings reach (ViNL pitches its camera 30 deg down, 0.35 m ahead).")
    near_m: PositiveFloat = Field(default=0.1, description="[choice] Depth is clipped to [near, far] and "
                                  "normalised to [0, 1]; a D435 reads nothing closer than ~0.11 m.")
    far_m: PositiveFloat = Field(default=3.0, description="Rays that hit nothing within this read far.")
    noise_std_m: NonNegFloat = Field(
        default=0.0, description="Gaussian noise per pixel, std noise_std_m * (depth / 1 m)^2: a stereo camera's "
        "error grows with the square of the distance. 0 in training sims.")
    missing_prob: Probability = Field(
        default=0.0, description="[choice] Chance a pixel has no reading; it reads 0 m (as a D435 reports it), "
        "so the normalised image shows it as nearest. 0 in training sims.")

    @model_validator(mode="after")
    def _range(self):
        if self.near_m >= self.far_m:
            raise ValueError(f"near_m ({self.near_m}) must be below far_m ({self.far_m})")
        return self
