"""Bezier residual control-point ranges (paper Table "ctrl_point"), metres, per swing leg."""

from __future__ import annotations

from hilma.spec.base import Range, Spec, rng

BEZIER_PARAM_NAMES = ("p0_x", "p0_y", "p1_x", "p1_y", "p1_z", "p2_x", "p2_y")


class ResidualSpec(Spec):
    """Quadratic Bezier with z(P0) = z(P2) = 0: seven free numbers per swing leg."""

    p0_x: Range = rng(-0.07, 0.03)
    p0_y: Range = rng(-0.1, 0.1)
    p1_x: Range = rng(-0.035, 0.035)
    p1_y: Range = rng(-0.1, 0.1)
    p1_z: Range = rng(-0.05, 0.05)
    p2_x: Range = rng(-0.03, 0.07)
    p2_y: Range = rng(-0.1, 0.1)

    def lows(self) -> tuple[float, ...]:
        return tuple(getattr(self, n).low for n in BEZIER_PARAM_NAMES)

    def highs(self) -> tuple[float, ...]:
        return tuple(getattr(self, n).high for n in BEZIER_PARAM_NAMES)
