"""Batched Go1 leg forward/inverse kinematics and footprint-to-base frame conversion."""

import numpy as np

from hilma.gait.go1 import HIP_POS, L1, L2, L3, LEG_SIDE, NUM_LEGS

_EPS = 1e-12


def leg_fk(q_leg: np.ndarray, side: np.ndarray) -> np.ndarray:
    """Foot position (...,3) in the hip frame from (hip, thigh, calf) angles (...,3).

    side is +1 (left) / -1 (right), broadcastable to q_leg[..., 0].
    """
    q_leg = np.asarray(q_leg, dtype=np.float64)
    q1, q2, q3 = q_leg[..., 0], q_leg[..., 1], q_leg[..., 2]
    x = -L2 * np.sin(q2) - L3 * np.sin(q2 + q3)
    # Leg plane coordinates before abduction: y' is the fixed offset, z' the sagittal depth.
    y_p = np.broadcast_to(np.asarray(side, dtype=np.float64) * L1, x.shape)
    z_p = -L2 * np.cos(q2) - L3 * np.cos(q2 + q3)
    y = y_p * np.cos(q1) - z_p * np.sin(q1)
    z = y_p * np.sin(q1) + z_p * np.cos(q1)
    return np.stack([x, y, z], axis=-1)


def leg_ik(p_hip: np.ndarray, side: np.ndarray) -> np.ndarray:
    """Joint angles (...,3) reaching hip-frame foot position p_hip (...,3), knee-backward branch.

    Picks the solution with the foot below the thigh in the leg plane (z' < 0)
    and q3 in [-pi, 0]; unreachable targets are clipped to the nearest pose.
    """
    # Derivation (checked by FK(IK(p)) tests): x^2 + z'^2 = l2^2 + l3^2 + 2 l2 l3 cos q3 gives q3;
    # (-x, r) = R (sin, cos)(q2 + atan2(B, A)) gives q2; (y, z) = Rx(q1) (s l1, -r) gives q1.
    # Components as contiguous arrays: every op below then runs on contiguous memory.
    x, y, z = np.array(np.moveaxis(np.asarray(p_hip, dtype=np.float64), -1, 0), order="C")
    side = np.asarray(side, dtype=np.float64)
    yy, zz = y * y, z * z
    cos_q3 = (x * x + yy + zz - L1**2 - L2**2 - L3**2) / (2.0 * L2 * L3)
    q3 = -np.arccos(np.clip(cos_q3, -1.0, 1.0))
    # r = |z'|: depth of the foot in the leg plane after removing the abduction offset.
    r = np.sqrt(np.maximum(yy + zz - L1**2, _EPS))
    a = L2 + L3 * np.cos(q3)
    b = L3 * np.sin(q3)
    q2 = np.arctan2(-x, r) - np.arctan2(b, a)
    q1 = np.arctan2(z, y) - np.arctan2(-r, side * L1)
    # Difference of two atan2 spans (-2pi, 2pi); wrap to (-pi, pi] (both angles in one call).
    q12 = np.stack([q1, q2])
    q1, q2 = np.arctan2(np.sin(q12), np.cos(q12))
    return np.stack([q1, q2, q3], axis=-1)


def foot_positions_base(q: np.ndarray) -> np.ndarray:
    """Foot positions (N,4,3) in the base frame from joint angles (N,12)."""
    q = np.asarray(q, dtype=np.float64)
    q_legs = q.reshape(q.shape[:-1] + (NUM_LEGS, 3))
    return leg_fk(q_legs, LEG_SIDE) + HIP_POS


def joint_targets_from_feet(feet_base: np.ndarray) -> np.ndarray:
    """Joint angles (N,12) putting the feet at base-frame positions (N,4,3)."""
    feet_base = np.asarray(feet_base, dtype=np.float64)
    q_legs = leg_ik(feet_base - HIP_POS, LEG_SIDE)
    return q_legs.reshape(q_legs.shape[:-2] + (3 * NUM_LEGS,))


def tilt_matrix(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Base orientation (N,3,3) relative to the footprint frame: Ry(pitch) @ Rx(roll) (ZYX Euler, yaw removed)."""
    roll = np.asarray(roll, dtype=np.float64)
    pitch = np.asarray(pitch, dtype=np.float64)
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    # Ry(pitch) @ Rx(roll) written out: every entry is a single product, so this equals the matrix product.
    rows = [cp, sp * sr, sp * cr, np.zeros_like(cr), cr, -sr, -sp, cp * sr, cp * cr]
    return np.stack(rows, axis=-1).reshape(roll.shape + (3, 3))


def footprint_to_base(
    p: np.ndarray,
    base_height: np.ndarray,
    roll: np.ndarray | None = None,
    pitch: np.ndarray | None = None,
) -> np.ndarray:
    """Footprint-frame points (N,4,3) to the base frame: R^T (p - (0, 0, h)), R = Ry(pitch) Rx(roll)."""
    p = np.asarray(p, dtype=np.float64)
    h = np.asarray(base_height, dtype=np.float64)
    shifted = p.copy()
    shifted[..., 2] -= h[..., None]
    if roll is None and pitch is None:
        return shifted
    roll = np.zeros_like(h) if roll is None else roll
    pitch = np.zeros_like(h) if pitch is None else pitch
    rot = tilt_matrix(roll, pitch)
    # Row-vector form of R^T v: v @ R.
    return shifted @ rot


def base_to_footprint(
    p: np.ndarray,
    base_height: np.ndarray,
    roll: np.ndarray | None = None,
    pitch: np.ndarray | None = None,
) -> np.ndarray:
    """Inverse of footprint_to_base: R p + (0, 0, h)."""
    p = np.asarray(p, dtype=np.float64)
    h = np.asarray(base_height, dtype=np.float64)
    if roll is not None or pitch is not None:
        roll = np.zeros_like(h) if roll is None else roll
        pitch = np.zeros_like(h) if pitch is None else pitch
        p = p @ np.swapaxes(tilt_matrix(roll, pitch), -1, -2)
    out = p.copy()
    out[..., 2] += h[..., None]
    return out
