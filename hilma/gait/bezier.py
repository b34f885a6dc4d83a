"""Quadratic Bezier swing residuals added on top of the nominal CPG foot trajectories."""

import numpy as np

from hilma.gait.cpg import command_terms, nominal_from_terms
from hilma.gait.go1 import LEG_PAIR, NEUTRAL_FOOT_XY

NUM_BEZIER_PARAMS = 7  # (P0x, P0y, P1x, P1y, P1z, P2x, P2y); P0z = P2z = 0


def bezier_points(params: np.ndarray) -> np.ndarray:
    """Control points (...,3,3) = [P0, P1, P2] from params (...,7); P0z = P2z = 0."""
    params = np.asarray(params, dtype=np.float64)
    zero = np.zeros(params.shape[:-1])
    p0 = np.stack([params[..., 0], params[..., 1], zero], axis=-1)
    p1 = params[..., 2:5]
    p2 = np.stack([params[..., 5], params[..., 6], zero], axis=-1)
    return np.stack([p0, p1, p2], axis=-2)


def bezier_residual(params: np.ndarray, s: np.ndarray) -> np.ndarray:
    """B(s) = (1-s)^2 P0 + 2s(1-s) P1 + s^2 P2, shape (...,3); z is 0 at s = 0 and 1."""
    return bezier_at(bezier_points(params), s)


def bezier_at(pts: np.ndarray, s: np.ndarray) -> np.ndarray:
    """bezier_residual from control points (...,3,3) = bezier_points(params), which envs keep per goal."""
    s = np.asarray(s, dtype=np.float64)[..., None]
    u = 1.0 - s
    return u**2 * pts[..., 0, :] + 2.0 * s * u * pts[..., 1, :] + s**2 * pts[..., 2, :]


def pair_params_to_legs(params: np.ndarray) -> np.ndarray:
    """Map per-diagonal-pair params (N,2,7) to per-leg params (N,4,7).

    The high-level goal carries 7 Bezier numbers per diagonal pair: pair 0
    drives FL and RR, pair 1 drives FR and RL. Both legs of a pair get the
    same params with no left/right mirroring of y.
    """
    params = np.asarray(params, dtype=np.float64)
    return params[..., LEG_PAIR, :]


def residual_for_legs(params: np.ndarray, is_swing: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Per-leg residual (N,4,3): Bezier(params (N,4,7), s) in swing, zero in stance.

    Note: a nonzero P0/P2 xy makes the reference jump at lift-off/touchdown,
    because the residual is zero during stance; only z is guaranteed continuous.
    """
    res = bezier_residual(params, s)
    return np.where(np.asarray(is_swing)[..., None], res, 0.0)


def reference_foot_targets(
    phi: np.ndarray,
    command: np.ndarray,
    bezier_params: np.ndarray,
    *,
    period_s: float,
    step_height_m: float,
    stance_z_m: float = 0.0,
    neutral_xy: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nominal CPG targets plus the swing-only Bezier residual; returns (pos, is_swing, s)."""
    refs = FootReferences(command, bezier_params, period_s=period_s, step_height_m=step_height_m,
                          stance_z_m=stance_z_m, neutral_xy=neutral_xy)
    return refs.at(phi)


class FootReferences:
    """reference_foot_targets of N envs with fixed goals, evaluated at any phase.

    The goal-only parts (stance travel, lift-off and touchdown points, Bezier control points) are computed
    when a goal changes, not at every policy step; at() gives the same numbers as reference_foot_targets.
    """

    def __init__(self, command: np.ndarray, bezier_params: np.ndarray, *, period_s: float, step_height_m: float,
                 stance_z_m: float = 0.0, neutral_xy: np.ndarray | None = None):
        self.neutral_xy = NEUTRAL_FOOT_XY if neutral_xy is None else np.asarray(neutral_xy, dtype=np.float64)
        self.period_s, self.step_height_m, self.stance_z_m = period_s, step_height_m, stance_z_m
        self.terms = command_terms(np.asarray(command, dtype=np.float64), self.neutral_xy, period_s)
        self.points = bezier_points(bezier_params)

    def update(self, ids: np.ndarray | slice, command: np.ndarray, bezier_params: np.ndarray) -> None:
        """New goals for envs ids: command (k,3), per-leg params (k,4,7)."""
        new = command_terms(np.asarray(command, dtype=np.float64), self.neutral_xy, self.period_s)
        for old, fresh in zip(self.terms, new):
            old[ids] = fresh
        self.points[ids] = bezier_points(bezier_params)

    def at(self, phi: np.ndarray, ids: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pos (k,4,3), is_swing (k,4), s (k,4)) of envs ids at phase phi (k,)."""
        terms = tuple(t[ids] for t in self.terms)
        pos, is_swing, s = nominal_from_terms(phi, terms, step_height_m=self.step_height_m,
                                              stance_z_m=self.stance_z_m)
        residual = np.where(is_swing[..., None], bezier_at(self.points[ids], s), 0.0)
        return pos + residual, is_swing, s


def sample_uniform(rng: np.random.Generator, low: np.ndarray, high: np.ndarray, n: int) -> np.ndarray:
    """n Bezier parameter vectors (n,7) drawn uniformly in the box [low, high]."""
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    return rng.uniform(low, high, size=(n, low.shape[-1]))
