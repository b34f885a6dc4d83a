"""The robot: which MJCF, the names of its parts in it, joint order, nominal pose, PD gains and motor limits
(Go1 defaults)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from hilma.spec.base import PositiveFloat, Spec, added_field

GO1_LEGS = ("FL", "FR", "RL", "RR")
GO1_JOINTS = tuple(f"{leg}_{part}_joint" for leg in GO1_LEGS for part in ("hip", "thigh", "calf"))


class RobotSpec(Spec):
    """A quadruped with 12 position-controlled joints; defaults are the Unitree Go1 (docs/facts.md#go1)."""

    name: str = "go1"
    mjcf: str | None = Field(
        default=None,
        description="Path to an MJCF of a 12-joint quadruped; None = the Go1 model hilma carries. The names below "
        "say where its parts are (hilma/sim/assets/go1/README.md, 'Another robot model').",
    )
    legs: tuple[str, ...] = GO1_LEGS
    joint_names: tuple[str, ...] = GO1_JOINTS
    foot_sites: tuple[str, ...] | None = Field(
        default=tuple(f"{leg}_foot" for leg in GO1_LEGS),
        description="The model's site at each foot centre (legs order), on the same body as the foot geom (a touch "
        "sensor only sees contacts of its own body); null = hilma adds one per foot, named <leg>_foot, at the "
        "foot geom's centre.",
    )
    base_body: str = "trunk"
    foot_geoms: tuple[str, ...] | None = added_field(
        None, description="The foot collision geom of each leg (legs order); null = <foot site>_geom (FL_foot_geom).")
    trunk_geoms: tuple[str, ...] | None = added_field(
        None, description="The base body's collision geoms that trunk contacts are read from; null = <base_body>_geom "
        "(trunk_geom); [] = every collision geom of base_body (for models whose trunk geoms have no names).")
    imu_site: str = added_field("imu", description="The site the gyro and velocimeter sit on.")
    actuators: Literal["replace", "model"] = added_field(
        "replace", description="replace: the model's actuators on the robot's joints are removed and hilma adds its "
        "own (position servos with kp/kd/torque_limit, or torque motors for explicit PD), named "
        "<joint without _joint>_motor; model: the model's actuators are used as they are (one per joint, in "
        "joint_names order, of the kind the env drives: position servos, or motors for explicit PD).")
    actuator_names: tuple[str, ...] | None = added_field(
        None, description="actuators: model only: the model's actuator of each joint (joint_names order); null = the "
        "one actuator whose transmission is that joint.")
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
        if self.foot_sites is not None and len(self.foot_sites) != len(self.legs):
            raise ValueError("foot_sites needs one site per leg")
        if self.foot_geoms is not None and len(self.foot_geoms) != len(self.legs):
            raise ValueError("foot_geoms needs one geom per leg")
        if self.actuator_names is not None:
            if self.actuators != "model":
                raise ValueError("actuator_names names the model's actuators: it needs actuators: model (with "
                                 "replace, hilma adds its own, named <joint without _joint>_motor)")
            if len(self.actuator_names) != n:
                raise ValueError(f"actuator_names needs {n} names (one per joint), got {len(self.actuator_names)}")
        return self

    @property
    def foot_site_names(self) -> tuple[str, ...]:
        """The foot sites hilma's sensors sit on: foot_sites, or the <leg>_foot sites hilma adds."""
        return self.foot_sites if self.foot_sites is not None else tuple(f"{leg}_foot" for leg in self.legs)

    @property
    def foot_geom_names(self) -> tuple[str, ...]:
        return self.foot_geoms if self.foot_geoms is not None else tuple(f"{s}_geom" for s in self.foot_site_names)

    @property
    def trunk_geom_names(self) -> tuple[str, ...]:
        """Named trunk geoms; empty = every collision geom of base_body."""
        return self.trunk_geoms if self.trunk_geoms is not None else (f"{self.base_body}_geom",)
