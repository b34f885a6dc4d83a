"""The robot: which MJCF, joint order, nominal pose, PD gains and motor limits (Go1 defaults)."""

from __future__ import annotations

from pydantic import Field, model_validator

from hilma.spec.base import PositiveFloat, Spec

GO1_LEGS = ("FL", "FR", "RL", "RR")
GO1_JOINTS = tuple(f"{leg}_{part}_joint" for leg in GO1_LEGS for part in ("hip", "thigh", "calf"))


class RobotSpec(Spec):
    """A quadruped with 12 position-controlled joints; defaults are the Unitree Go1 (docs/facts.md#go1)."""

    name: str = "go1"
    mjcf: str | None = Field(
        default=None,
        description="Path to a compatible MJCF (same joint/foot names); None = the Go1 model hilma carries.",
    )
    legs: tuple[str, ...] = GO1_LEGS
    joint_names: tuple[str, ...] = GO1_JOINTS
    foot_sites: tuple[str, ...] = tuple(f"{leg}_foot" for leg in GO1_LEGS)
    base_body: str = "trunk"
    default_joint_pos_rad: tuple[float, ...] = (0.0, 0.9, -1.8) * 4
    base_init_height_m: PositiveFloat = 0.30
    nominal_base_height_m: PositiveFloat = Field(
        default=0.285, description="Trunk height with feet on the ground in the default pose (foot r=0.02)."
    )
    # [choice] The paper gives no gains. Stiffer than legged_gym's A1 (20/0.5) because the
    # controller must place swing feet within centimetres.
    kp_nm_per_rad: PositiveFloat = 30.0
    kd_nms_per_rad: PositiveFloat = 0.8
    torque_limit_nm: tuple[float, ...] = (23.7, 23.7, 35.55) * 4
    velocity_limit_rad_s: tuple[float, ...] = (30.1, 30.1, 20.06) * 4
    action_scale_rad: PositiveFloat = Field(
        default=0.25, description="Policy action a maps to a joint target offset of action_scale * a."
    )
    foot_radius_m: PositiveFloat = 0.02

    @model_validator(mode="after")
    def _sizes(self):
        n = len(self.joint_names)
        for field in ("default_joint_pos_rad", "torque_limit_nm", "velocity_limit_rad_s"):
            if len(getattr(self, field)) != n:
                raise ValueError(f"{field} needs {n} values (one per joint), got {len(getattr(self, field))}")
        if len(self.foot_sites) != len(self.legs):
            raise ValueError("foot_sites needs one site per leg")
        return self
