"""The CPG trot: gait period, swing apex, and the base-command ranges the controller is trained on."""

from __future__ import annotations

from pydantic import Field

from hilma.spec.base import PositiveFloat, Range, Spec, rng


class GaitSpec(Spec):
    """Fixed-parameter trot (paper Sec. IV-A). Commands are also the CPG parameters."""

    # [choice] The paper does not give T_g; 0.5 s (2 Hz, T_sw = 0.25 s) is a common Go1 trot and
    # keeps the stride at 1 m/s (0.25 m) inside the leg's workspace.
    period_s: PositiveFloat = 0.5
    step_height_m: PositiveFloat = Field(default=0.10, description="Nominal swing apex (Sec. V-C).")
    vx_m_s: Range = rng(-1.0, 1.0)
    vy_m_s: Range = rng(-0.3, 0.3)
    yaw_rate_rad_s: Range = rng(-1.0, 1.0)

    def command_lows(self) -> tuple[float, float, float]:
        """(vx, vy, yaw rate): the low ends of the command ranges, in the controller's command order."""
        return self.vx_m_s.low, self.vy_m_s.low, self.yaw_rate_rad_s.low

    def command_highs(self) -> tuple[float, float, float]:
        return self.vx_m_s.high, self.vy_m_s.high, self.yaw_rate_rad_s.high

    @property
    def swing_period_s(self) -> float:
        return self.period_s / 2
