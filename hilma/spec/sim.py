"""MuJoCo physics settings: timestep, substeps per policy step, solver and contact model."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from hilma.spec.base import PositiveFloat, PositiveInt, Spec, added_field
from hilma.spec.limits import MAX_THREADS


class SimSpec(Spec):
    """Physics of the training simulator.

    [choice] 200 Hz physics with PD inside MuJoCo's position actuators and a 50 Hz policy (4 substeps):
    the paper runs PD at 1 kHz, but on 2 CPU cores 1 kHz costs 5x the samples/s; 200 Hz is legged_gym's
    rate. The gazebo-like suite evaluates at 1 kHz. Pyramidal cones with condim-3 feet are ~4.8x faster
    than elliptic/condim-6 (docs/measured.md#mujoco); the suite switches to elliptic.
    """

    timestep_s: PositiveFloat = 0.005
    substeps: PositiveInt = Field(default=4, description="Physics steps per policy step (50 Hz at 0.005 s).")
    integrator: Literal["euler", "implicitfast", "implicit", "rk4"] = "implicitfast"
    solver: Literal["newton", "cg", "pgs"] = "newton"
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"
    impratio: PositiveFloat = 1.0
    iterations: PositiveInt = 20
    ls_iterations: PositiveInt = 10
    foot_condim: Literal[1, 3, 4, 6] = 3
    floor_friction: PositiveFloat = 1.0
    threads: PositiveInt = Field(default=2, le=MAX_THREADS, description="Worker threads stepping the batch of envs.")
    warmstart: Literal["cold", "carried"] = added_field(
        "cold",
        description="The contact solver's warmstart across calls into MuJoCo. cold: each batched call starts it "
        "from zero (mujoco.rollout returns no warmstart), which is every policy step in the training sim and "
        "every physics step with explicit PD. carried: each env keeps its own MjData and steps with mj_step, "
        "as plain MuJoCo does (explicit PD only; slower, one Python call per env and physics step).",
    )

    @property
    def policy_dt_s(self) -> float:
        return self.timestep_s * self.substeps
