"""Gait math for HiLMa-Res: CPG trot clock, Bezier swing residuals and Go1 leg kinematics (batched numpy).

Conventions (all functions are float64 numpy, batched over a leading env dimension N):

- Legs are ordered FL, FR, RL, RR (index 0..3). Joints are 12 in the order
  FL_hip, FL_thigh, FL_calf, FR_hip, ..., RR_calf (hip = abduction about x,
  thigh and calf about y).
- Trot: diagonal pairs swing together; FL+RR have phase offset 0, FR+RL pi.
  Diagonal pair 0 = (FL, RR), pair 1 = (FR, RL).
- Global gait phase phi = 2*pi*t/T_g mod 2*pi; leg phase = (phi + offset) mod 2*pi.
  A leg swings for leg phase in [0, pi) and stands for [pi, 2*pi).
  Normalised swing time s = leg_phase/pi; normalised stance time = (leg_phase - pi)/pi.
  T_sw = T_g/2.
- Base footprint frame: origin = ground projection of the base origin, yaw-aligned
  with the base, x forward, y left, z up, z = 0 at the ground.
- Base orientation relative to the footprint frame is Ry(pitch) @ Rx(roll)
  (ZYX Euler angles with the yaw removed).
- Go1 geometry in go1.py: hips at (+-0.1881, +-0.04675, 0) in the base frame,
  l1 = 0.08 (abduction offset, +y left / -y right), l2 = l3 = 0.213. Neutral foot
  xy = hip xy + (0, side*l1), side = +1 left, -1 right.
- Bezier residual params per leg: (P0x, P0y, P1x, P1y, P1z, P2x, P2y), P0z = P2z = 0,
  applied only in swing; a planner goal gives 7 params per diagonal pair, mapped to
  both legs of the pair unchanged (no mirroring).
"""

from hilma.gait.bezier import (
    NUM_BEZIER_PARAMS,
    FootReferences,
    bezier_points,
    bezier_residual,
    pair_params_to_legs,
    reference_foot_targets,
    residual_for_legs,
    sample_uniform,
)
from hilma.gait.cpg import (
    gait_phase,
    leg_phases,
    nominal_foot_targets,
    quintic_blend,
    segment_time,
    stance_displacement,
    stance_time,
    swing_height_profile,
    swing_mask,
    swing_time,
)
from hilma.gait.go1 import (
    DIAGONAL_PAIRS,
    HIP_POS,
    HIP_XY,
    JOINT_NAMES,
    L1,
    L2,
    L3,
    LEG_NAMES,
    LEG_PAIR,
    LEG_SIDE,
    NEUTRAL_FOOT_XY,
    TROT_PHASE_OFFSETS,
)
from hilma.gait.kinematics import (
    base_to_footprint,
    foot_positions_base,
    footprint_to_base,
    joint_targets_from_feet,
    leg_fk,
    leg_ik,
    tilt_matrix,
)

__all__ = [
    "DIAGONAL_PAIRS",
    "FootReferences",
    "HIP_POS",
    "HIP_XY",
    "JOINT_NAMES",
    "L1",
    "L2",
    "L3",
    "LEG_NAMES",
    "LEG_PAIR",
    "LEG_SIDE",
    "NEUTRAL_FOOT_XY",
    "NUM_BEZIER_PARAMS",
    "TROT_PHASE_OFFSETS",
    "base_to_footprint",
    "bezier_points",
    "bezier_residual",
    "foot_positions_base",
    "footprint_to_base",
    "gait_phase",
    "joint_targets_from_feet",
    "leg_fk",
    "leg_ik",
    "leg_phases",
    "nominal_foot_targets",
    "pair_params_to_legs",
    "quintic_blend",
    "reference_foot_targets",
    "residual_for_legs",
    "sample_uniform",
    "segment_time",
    "stance_displacement",
    "stance_time",
    "swing_height_profile",
    "swing_mask",
    "swing_time",
    "tilt_matrix",
]
