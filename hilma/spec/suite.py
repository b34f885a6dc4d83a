"""Evaluation suites: controller tracking, the gazebo-like sim-to-sim NavLoad protocol (Table I), and the Dribble
protocols (command tracking, the U-turn of Fig. 5) and StepOStone's (Table II) in the training sim or a gazebo-like
domain."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from pydantic import model_validator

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


class SimToSimPhysics(Spec):
    """The robot's side of a gazebo-like domain (the defaults): 1 kHz physics with PD at that rate on torque
    motors with torque-speed limits, elliptic cones and condim-6 feet, another floor friction, action latency.
    NavLoad's and Dribble's gazebo-like domains share it; each adds its objects' differences."""

    sim: SimSpec = SimSpec(
        timestep_s=0.001, substeps=20, cone="elliptic", impratio=10.0, foot_condim=6, warmstart="carried",
        iterations=50, floor_friction=0.8,
    )
    explicit_pd: bool = Field(default=True, description="PD every physics step on torque motors (not actuators).")
    action_latency_s: NonNegFloat = 0.02
    motor: MotorModel = MotorModel()

    def zero_torque_speed(self) -> tuple[float, ...] | None:
        """The motors' no-load speeds where the torque-speed limit is on, else None."""
        return self.motor.zero_torque_speed_rad_s if self.motor.enabled else None


class NavLoadSuite(SimToSimPhysics):
    """Table I's protocol in a physics that differs from training in the ways that matter."""

    kind: Literal["navload"] = "navload"
    name: str
    load_size_m: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.28, 0.22, 0.17)
    load_mass_kg: PositiveFloat = 2.0
    load_friction: PositiveFloat = Field(
        default=0.65, description="The load geom's friction. MuJoCo takes the larger of a contact's two geoms, so "
        "against the floor (sim.floor_friction) and the feet a value below theirs changes nothing: a slippery load "
        "is load_floor_friction.")
    load_floor_friction: PositiveFloat | None = added_field(
        None, description="The friction of the load's contacts with the floor (an explicit contact pair), whatever "
        "either geom's own; None = MuJoCo's rule, the larger of load_friction and sim.floor_friction.")
    load_chamfer: bool = Field(default=True, description="Not a perfect cube: bevelled edges (a mesh-free hull).")
    load_solref: tuple[PositiveFloat, PositiveFloat] | None = added_field(
        None, description="The load's contact (time constant s, damping ratio): how soft it meets the floor and "
        "the robot; None = MuJoCo's default (0.02, 1).")
    position_noise: PositionNoise = PositionNoise()
    trunk_contact_is_fall: bool = Field(
        default=False,
        description="[choice] False: only the controller's tilt and base-height terminations end an attempt; "
        "the trunk touching the load (a tipped box, a push with the body) is part of pushing. Measured: every "
        "early 'fall' of the base planner here was an upright robot whose trunk touched a tipped load.",
    )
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

    def attempt_count(self) -> int:
        return len(self.goals_relative_to_load_m) * self.attempts_per_goal

    def protocol_line(self) -> str:
        attempts = self.attempt_count()
        return f"{attempts} attempts of at most {self.timeout_s:g} s side by side"


class DribblePhysics(SimToSimPhysics):
    """Dribble's gazebo-like domain: the robot's physics as NavLoad's gazebo-like suite (SimToSimPhysics) and the
    ball's own differences: size, mass, rolling resistance, drag, a noisy detection."""

    name: str = Field(default="gazebo-like", description="The domain's name in tables and MLflow runs.")
    ball_radius_m: PositiveFloat = Field(
        default=0.1, description="[choice] The radius of DribbleBot's ball.urdf (its env builds 0.0889 m).")
    ball_mass_kg: PositiveFloat = Field(
        default=0.318, description="[choice] DribbleBot's nominal mass unscaled: heavier than every training ball "
        "(0.16-0.25 kg).")
    ball_rolling_friction_m: NonNegFloat = Field(
        default=0.002, description="[choice] Rolling resistance (MuJoCo's rolling friction, condim 6; a "
        "resistance coefficient of 0.02 for this ball); the training ball rolls freely and only drag slows it.")
    ball_drag_coefficient: NonNegFloat = Field(
        default=0.8, description="[choice] c of F = -c v|v|, fixed: the top of the training range.")
    ball_position_noise_m: NonNegFloat = Field(
        default=0.02, description="[choice] Std of Gaussian noise on each observed ball position (a camera's "
        "detection); the training sim's detection is exact, only stale at times.")


class DribbleSuiteBase(Spec):
    """What both Dribble protocols have: where they run and how many episodes, side by side."""

    name: str
    physics: DribblePhysics | None = Field(
        default=None, description="None = the planner's training sim, the ball's mass and drag drawn per episode "
        "from the task's ranges (seeded); else a gazebo-like domain.")
    seed: NonNegInt = 2024
    lost_ball_m: PositiveFloat = Field(default=1.0, description="An episode lost the ball if the robot-ball "
                                       "distance ever exceeded this.")
    moving_l1_m_s: NonNegFloat = Field(
        default=0.15, description="The ball's direction counts only while |v_x| + |v_y| >= this (Fig. 5).")

    def domain_name(self) -> str:
        return "train" if self.physics is None else self.physics.name

    def attempt_count(self) -> int:
        return self.episodes


class DribbleTrackingSuite(DribbleSuiteBase):
    """Commands from the training ranges (a new one every task.command_resample_s), fixed seeds."""

    kind: Literal["dribble_tracking"] = "dribble_tracking"
    episodes: Episodes = 16
    episode_length_s: PositiveFloat = Field(default=40.0, le=MAX_EPISODE_S)
    settle_s: NonNegFloat = Field(
        default=3.0, description="[choice] The ball's velocity is measured from this long after each new command "
        "(and the episode's start) on: a turn of up to 180 degrees takes the U-turn's latency bar (3 s).")

    def smoke(self) -> "DribbleTrackingSuite":
        """The least that still runs every code path (`--smoke`)."""
        return self.model_copy(update={"episodes": 1, "episode_length_s": 2.0, "settle_s": 0.5})

    def protocol_line(self) -> str:
        return f"{self.episodes} episodes of {self.episode_length_s:g} s side by side"


class DribbleUTurnSuite(DribbleSuiteBase):
    """Fig. 5's U-turn: the commanded direction steps 0 -> 90 -> 180 degrees at a fixed speed."""

    kind: Literal["dribble_uturn"] = "dribble_uturn"
    episodes: Episodes = Field(default=8, description="[choice] Episodes with small start perturbations (and, in "
                               "the training sim, their own ball mass and drag): the pass counts are rates.")
    speed_m_s: PositiveFloat = Field(
        default=0.35, description="[choice] The paper gives no speed: at 0.35 m/s the 8.5 s 90-degree leg is "
        "3.0 m if tracked at once, so the 3.3 m width leaves room only for a sharp turn.")
    segments: tuple[tuple[NonNegFloat, float], ...] = Field(
        default=((0.0, 0.0), (9.6, 90.0), (18.1, 180.0)), min_length=2,
        description="(start s, commanded direction deg) of each segment (Fig. 5).")
    end_s: PositiveFloat = Field(default=31.5, le=MAX_EPISODE_S, description="The last segment ends here.")
    max_width_m: PositiveFloat = Field(default=3.3, description="Pass: the ball's path extends at most this along "
                                       "the second segment's direction (the robot's and ball's together are "
                                       "reported beside it).")
    max_direction_error_deg: PositiveFloat = Field(
        default=20.0, description="Pass: the mean ball direction error over each segment's second half, and the "
        "band a turn must settle into.")
    max_turn_latency_s: PositiveFloat = Field(
        default=3.0, description="Pass: after each turn command the ball's direction stays within "
        "max_direction_error_deg from at most this long after it on.")
    robot_yaw_jitter_rad: NonNegFloat = Field(default=0.05, description="[choice] Start perturbations: the "
                                              "robot's yaw U(-j, j) ...")
    ball_start_m: tuple[float, float] = Field(default=(0.45, 0.0), description="... the ball this far ahead / left "
                                              "of the base ...")
    ball_jitter_m: NonNegFloat = Field(default=0.03, description="... +- this in x and y.")

    @model_validator(mode="after")
    def _schedule(self):
        starts = [t for t, _ in self.segments]
        if starts[0] != 0.0 or any(b <= a for a, b in zip(starts, starts[1:])):
            raise ValueError("segments must start at 0 s and follow one another")
        if self.end_s <= starts[-1]:
            raise ValueError(f"end_s must be after the last segment's start ({starts[-1]:g} s)")
        return self

    @property
    def episode_length_s(self) -> float:
        return self.end_s

    def smoke(self) -> "DribbleUTurnSuite":
        """The least that still runs every code path (`--smoke`): the same turns, 1 s apart."""
        segments = tuple((float(i), angle) for i, (_, angle) in enumerate(self.segments))
        return self.model_copy(update={"episodes": 1, "segments": segments, "end_s": float(len(segments))})

    def protocol_line(self) -> str:
        return f"{self.episodes} U-turns of {self.end_s:g} s side by side"


class StepOStonePhysics(SimToSimPhysics):
    """StepOStone's gazebo-like domain: the robot's physics as NavLoad's gazebo-like suite (SimToSimPhysics) and
    the depth camera's differences from the training sim's exact image: a real depth camera's noise and holes."""

    name: str = Field(default="gazebo-like", description="The domain's name in tables and MLflow runs.")
    depth_noise_std_m: NonNegFloat = Field(
        default=0.01, description="[choice] DepthCameraSpec.noise_std_m: 1 cm at 1 m, 4 cm at 2 m (a D435's ~2% "
        "error at 2 m).")
    depth_missing_prob: NonNegFloat = Field(
        default=0.02, le=1.0, description="[choice] DepthCameraSpec.missing_prob: 2% of pixels without a reading "
        "(they read 0 m, as a D435 reports them).")


class StepOStoneSuite(Spec):
    """Table II's protocol: trials side by side, each a course of its own (the suite's seed and the trial's
    index), walked at the task's forward speed to the trial's end, the course's end or a fall."""

    kind: Literal["stepostone"] = "stepostone"
    name: str
    physics: StepOStonePhysics | None = Field(
        default=None, description="None = the planner's training sim (its exact depth image); else a gazebo-like "
        "domain.")
    trials: Episodes = Field(default=4, description="Table II's 4 trials.")
    trial_length_s: PositiveFloat = Field(default=20.0, le=MAX_EPISODE_S, description="The paper's 20 s trials.")
    seed: NonNegInt = 2026

    def domain_name(self) -> str:
        return "train" if self.physics is None else self.physics.name

    def smoke(self) -> "StepOStoneSuite":
        """The least that still runs every code path (`--smoke`)."""
        return self.model_copy(update={"trials": 1, "trial_length_s": 2.0})

    def protocol_line(self) -> str:
        return f"{self.trials} trials of {self.trial_length_s:g} s side by side"

    def attempt_count(self) -> int:
        return self.trials


Suite = tagged_union(TrackingSuite, NavLoadSuite, DribbleTrackingSuite, DribbleUTurnSuite, StepOStoneSuite)
