"""CPG trot clock and nominal (residual-free) foot trajectories in the base footprint frame."""

import numpy as np

from hilma.gait.go1 import NEUTRAL_FOOT_XY, TROT_PHASE_OFFSETS

TWO_PI = 2.0 * np.pi


def gait_phase(t: np.ndarray, period_s: float) -> np.ndarray:
    """Global gait phase phi = 2*pi*t/T_g wrapped to [0, 2pi); t is (N,) seconds."""
    return np.mod(TWO_PI * np.asarray(t, dtype=np.float64) / period_s, TWO_PI)


def leg_phases(phi: np.ndarray) -> np.ndarray:
    """Per-leg phase (N,4) = (phi + trot offset) mod 2pi, legs FL, FR, RL, RR."""
    phi = np.asarray(phi, dtype=np.float64)
    return np.mod(phi[..., None] + TROT_PHASE_OFFSETS, TWO_PI)


def swing_mask(leg_phase: np.ndarray) -> np.ndarray:
    """True where the leg is in swing, i.e. leg phase in [0, pi)."""
    return np.asarray(leg_phase) < np.pi


def swing_time(leg_phase: np.ndarray) -> np.ndarray:
    """Normalised swing time s = leg_phase/pi (meaningful only in swing)."""
    return np.asarray(leg_phase, dtype=np.float64) / np.pi


def stance_time(leg_phase: np.ndarray) -> np.ndarray:
    """Normalised stance time (leg_phase - pi)/pi (meaningful only in stance)."""
    return (np.asarray(leg_phase, dtype=np.float64) - np.pi) / np.pi


def segment_time(leg_phase: np.ndarray) -> np.ndarray:
    """Normalised time in [0,1) within the current swing or stance segment."""
    leg_phase = np.asarray(leg_phase, dtype=np.float64)
    return np.where(swing_mask(leg_phase), swing_time(leg_phase), stance_time(leg_phase))


def stance_displacement(command: np.ndarray, neutral_xy: np.ndarray, period_s: float) -> np.ndarray:
    """Foot xy travel d (N,4,2) over one stance: (v + omega x r) * T_g/2.

    The foot moves by -d relative to the base while on the ground, so the
    base advances by v*T_g/2 (plus the yaw contribution) per stance.
    """
    command = np.asarray(command, dtype=np.float64)
    v = command[..., None, 0:2]  # (N,1,2)
    yaw_rate = command[..., None, 2]  # (N,1)
    rx, ry = neutral_xy[:, 0], neutral_xy[:, 1]
    # omega x r for omega = (0, 0, w) and r = (rx, ry, 0).
    omega_cross_r = np.stack([-yaw_rate * ry, yaw_rate * rx], axis=-1)  # (N,4,2)
    return (v + omega_cross_r) * (0.5 * period_s)


def quintic_blend(s: np.ndarray) -> np.ndarray:
    """10s^3 - 15s^4 + 6s^5: 0->1 with zero velocity and acceleration at both ends."""
    s = np.asarray(s, dtype=np.float64)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def swing_height_profile(s: np.ndarray) -> np.ndarray:
    """64 s^3 (1-s)^3: unit apex at s=0.5, zero height and vertical speed at both ends."""
    s = np.asarray(s, dtype=np.float64)
    return 64.0 * s**3 * (1.0 - s) ** 3


def command_terms(command: np.ndarray, neutral_xy: np.ndarray, period_s: float) -> tuple[np.ndarray, ...]:
    """The parts of the nominal trajectories that depend only on the command: stance travel d (N,4,2) and
    the lift-off and touchdown points (N,4,2). Envs compute them once per goal (see nominal_from_terms)."""
    d = stance_displacement(command, neutral_xy, period_s)
    return d, neutral_xy - 0.5 * d, neutral_xy + 0.5 * d


def nominal_from_terms(
    phi: np.ndarray,
    terms: tuple[np.ndarray, ...],
    *,
    step_height_m: float,
    stance_z_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """nominal_foot_targets at phase phi (N,) from command_terms(...) of the same N envs."""
    d, lift_off, touchdown = terms
    leg_phase = leg_phases(phi)
    is_swing = swing_mask(leg_phase)
    s = segment_time(leg_phase)
    swing_xy = lift_off + quintic_blend(s)[..., None] * d
    swing_z = stance_z_m + step_height_m * swing_height_profile(s)
    # Constant velocity -d/(T_g/2) relative to the base while on the ground.
    stance_xy = touchdown - s[..., None] * d
    xy = np.where(is_swing[..., None], swing_xy, stance_xy)
    z = np.where(is_swing, swing_z, stance_z_m)
    pos = np.concatenate([xy, z[..., None]], axis=-1)
    return pos, is_swing, s


def nominal_foot_targets(
    phi: np.ndarray,
    command: np.ndarray,
    *,
    period_s: float,
    step_height_m: float,
    stance_z_m: float = 0.0,
    neutral_xy: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nominal trot foot targets in the footprint frame.

    phi (N,), command (N,3) = (vx, vy, yaw_rate). Returns pos (N,4,3),
    is_swing (N,4) bool and s (N,4) normalised time within the current
    swing or stance. Stance runs linearly from touchdown neutral + d/2 to
    lift-off neutral - d/2; swing goes back with a quintic xy blend and a
    64 s^3 (1-s)^3 height bump, so the path is continuous at both transitions.
    """
    neutral_xy = NEUTRAL_FOOT_XY if neutral_xy is None else np.asarray(neutral_xy, dtype=np.float64)
    return nominal_from_terms(phi, command_terms(command, neutral_xy, period_s),
                              step_height_m=step_height_m, stance_z_m=stance_z_m)
