"""Evaluation suites: controller tracking, and the gazebo-like sim-to-sim NavLoad protocol (Table I)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from hilma.spec.base import NonNegFloat, NonNegInt, PositiveFloat, Spec, added_field, tagged_union
from hilma.spec.limits import MAX_EPISODE_S, MAX_EPISODES, EnvCount, Episodes
from hilma.spec.sim import SimSpec


class TrackingSuite(Spec):
    """Controller tracking: goals sampled from the paper's ranges with fixed seeds, 80 s episodes."""

    kind: Literal["tracking"] = "tracking"
    name: str
    episodes: Episodes = 8
    episode_length_s: PositiveFloat = Field(default=80.0, le=MAX_EPISODE_S)
    resample_interval_s: PositiveFloat = 10.0
    seed: NonNegInt = 12345
    num_envs: EnvCount = 8
    sim: SimSpec | None = Field(default=None, description="None = the training simulator.")
    dynamics_randomization: bool = False

    def smoke(self) -> "TrackingSuite":
        """The least that still runs every code path (`--smoke`)."""
        return self.model_copy(update={"episodes": 1, "num_envs": 1, "episode_length_s": 2.0,
                                       "resample_interval_s": 1.0})


class PositionNoise(Spec):
    """UWB-like load position noise: std grows as the robot gets near the load (body occludes the tag)."""

    far_std_m: NonNegFloat = 0.02
    near_std_m: NonNegFloat = 0.08
    near_radius_m: PositiveFloat = 0.6


class MotorModel(Spec):
    """Torque-speed limit: available torque falls linearly from the stall torque to 0 at max speed."""

    enabled: bool = True
    stall_torque_scale: PositiveFloat = 1.0
    zero_torque_speed_rad_s: tuple[PositiveFloat, ...] = (30.1, 30.1, 20.06) * 4


class NavLoadSuite(Spec):
    """Table I's protocol in a physics that differs from training in the ways that matter."""

    kind: Literal["navload"] = "navload"
    name: str
    sim: SimSpec = SimSpec(
        timestep_s=0.001, substeps=20, cone="elliptic", impratio=10.0, foot_condim=6, warmstart="carried",
        iterations=50, floor_friction=0.8,
    )
    load_size_m: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.28, 0.22, 0.17)
    load_mass_kg: PositiveFloat = 2.0
    load_friction: PositiveFloat = 0.65
    load_chamfer: bool = Field(default=True, description="Not a perfect cube: bevelled edges (a mesh-free hull).")
    load_solref: tuple[PositiveFloat, PositiveFloat] | None = added_field(
        None, description="The load's contact (time constant s, damping ratio): how soft it meets the floor and "
        "the robot; None = MuJoCo's default (0.02, 1).")
    position_noise: PositionNoise = PositionNoise()
    explicit_pd: bool = Field(default=True, description="PD every physics step on torque motors (not actuators).")
    action_latency_s: NonNegFloat = 0.02
    trunk_contact_is_fall: bool = Field(
        default=False,
        description="[choice] False: only the controller's tilt and base-height terminations end an attempt; "
        "the trunk touching the load (a tipped box, a push with the body) is part of pushing. Measured: every "
        "early 'fall' of the base planner here was an upright robot whose trunk touched a tipped load.",
    )
    motor: MotorModel = MotorModel()
    goals_relative_to_load_m: tuple[tuple[float, float], ...] = Field(
        default=((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)), max_length=MAX_EPISODES)
    attempts_per_goal: Episodes = 2
    robot_start_behind_load_m: PositiveFloat = 1.0
    timeout_s: PositiveFloat = Field(default=60.0, le=MAX_EPISODE_S)
    success_radius_m: PositiveFloat = Field(default=0.6, description="Table I's goal disc: an attempt succeeds "
                                            "when the load's centre enters it (time of entry = its time).")
    precision_radii_m: tuple[PositiveFloat, ...] = added_field(
        (0.3, 0.15), description="Smaller discs: success there means the load is at rest inside the disc when "
        "the attempt ends.")
    rest_speed_m_s: PositiveFloat = added_field(0.02, description="The load is at rest below this speed ...")
    rest_s: PositiveFloat = added_field(1.0, description="... held this long. An attempt ends when the load, "
                                        "having entered the success disc, is at rest, or at timeout_s.")
    seed: NonNegInt = 2024

    def smoke(self) -> "NavLoadSuite":
        """The least that still runs every code path (`--smoke`)."""
        return self.model_copy(update={"goals_relative_to_load_m": self.goals_relative_to_load_m[:1],
                                       "attempts_per_goal": 1, "timeout_s": 3.0})


Suite = tagged_union(TrackingSuite, NavLoadSuite)
