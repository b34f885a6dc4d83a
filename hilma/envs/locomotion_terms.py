"""The controller's reward and termination terms: plain functions of one step's state, named in the spec."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class LocoState:
    """Everything the terms read, for N envs after one policy step (numpy, SI units)."""

    foot_pos_fp: np.ndarray  # (N,4,3) actual feet, footprint frame
    foot_target_fp: np.ndarray  # (N,4,3) references: swing = CPG + Bezier, stance = touchdown point
    is_swing: np.ndarray  # (N,4)
    rpy: np.ndarray  # (N,3)
    ang_vel_body: np.ndarray  # (N,3)
    lin_vel_yaw: np.ndarray  # (N,3) base linear velocity in the yaw frame
    base_height: np.ndarray  # (N,)
    command: np.ndarray  # (N,3) vx, vy, yaw rate
    yaw_error: np.ndarray  # (N,) wrap(desired heading - heading)
    action: np.ndarray  # (N,12)
    last_action: np.ndarray  # (N,12)
    torque: np.ndarray  # (N,12)
    trunk_contact: np.ndarray  # (N,) bool


def _sum_last(v: np.ndarray) -> np.ndarray:
    """v.sum(axis=-1) for a short last axis (< 8, where numpy adds left to right: the same bits), without a
    reduction's per-call overhead."""
    total = v[..., 0].copy()
    for k in range(1, v.shape[-1]):
        total += v[..., k]
    return total


def foot_tracking(s: LocoState, sigma_per_m: float) -> np.ndarray:
    """exp(-sigma_e * ||x_e - (xi_n + xi_r)||), mean over feet (paper Sec. IV-B4)."""
    d = s.foot_pos_fp - s.foot_target_fp
    err = np.sqrt(_sum_last(d * d))
    return _sum_last(np.exp(-sigma_per_m * err)) / d.shape[1]


def base_velocity_tracking(s: LocoState, sigma_m2_s2: float) -> np.ndarray:
    d = s.command[:, :2] - s.lin_vel_yaw[:, :2]
    return np.exp(-_sum_last(d * d) / sigma_m2_s2)


def yaw_rate_tracking(s: LocoState, sigma_rad2_s2: float) -> np.ndarray:
    return np.exp(-((s.command[:, 2] - s.ang_vel_body[:, 2]) ** 2) / sigma_rad2_s2)


def yaw_tracking(s: LocoState, sigma_rad: float) -> np.ndarray:
    """Yaw *position* tracking: the heading integrated from the yaw-rate command."""
    return np.exp(-np.abs(s.yaw_error) / sigma_rad)


def ang_vel_xy(s: LocoState) -> np.ndarray:
    w = s.ang_vel_body[:, :2]
    return _sum_last(w * w)


def lin_vel_z(s: LocoState) -> np.ndarray:
    return s.lin_vel_yaw[:, 2] ** 2


def orientation(s: LocoState) -> np.ndarray:
    return s.rpy[:, 0] ** 2 + s.rpy[:, 1] ** 2


def base_height(s: LocoState, target_m: float) -> np.ndarray:
    return (s.base_height - target_m) ** 2


def action_rate(s: LocoState) -> np.ndarray:
    return np.sum((s.action - s.last_action) ** 2, axis=1)


def torques(s: LocoState) -> np.ndarray:
    return np.sum(s.torque**2, axis=1)


REWARD_TERMS = {f.__name__: f for f in (foot_tracking, base_velocity_tracking, yaw_rate_tracking, yaw_tracking,
                                        ang_vel_xy, lin_vel_z, orientation, base_height, action_rate, torques)}


def base_contact(s: LocoState) -> np.ndarray:
    return s.trunk_contact


def tilt(s: LocoState, max_rad: float) -> np.ndarray:
    return (np.abs(s.rpy[:, 0]) > max_rad) | (np.abs(s.rpy[:, 1]) > max_rad)


def base_too_low(s: LocoState, min_height_m: float) -> np.ndarray:
    return s.base_height < min_height_m


TERMINATION_TERMS = {f.__name__: f for f in (base_contact, tilt, base_too_low)}
