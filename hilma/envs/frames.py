"""Frame helpers shared by envs: quaternion -> roll/pitch/yaw, world <-> footprint (yaw-aligned) frame."""

from __future__ import annotations

import numpy as np


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """(N,4) wxyz quaternions -> (N,3) roll, pitch, yaw (ZYX Euler)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def world_to_footprint(p: np.ndarray, base_xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """World points (N,K,3) -> footprint frame (origin under the base, yaw-aligned, z from the ground)."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    dx = p[..., 0] - base_xy[:, None, 0]
    dy = p[..., 1] - base_xy[:, None, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, p[..., 2]], axis=-1)


def footprint_to_world(p: np.ndarray, base_xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = c * p[..., 0] - s * p[..., 1] + base_xy[:, None, 0]
    y = s * p[..., 0] + c * p[..., 1] + base_xy[:, None, 1]
    return np.stack([x, y, p[..., 2]], axis=-1)


def rotate_yaw(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate world xy vectors (N,2) into the yaw frame."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)
