"""Frame helpers shared by envs: quaternion -> roll/pitch/yaw, world <-> footprint (yaw-aligned) frame."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """(N,4) wxyz quaternions -> (N,3) roll, pitch, yaw (ZYX Euler)."""
    w, x, y, z = np.array(q.T, order="C")  # contiguous rows: the columns of a state array are strided
    yy = y * y
    rpy = np.empty((q.shape[0], 3))
    np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + yy), out=rpy[:, 0])
    np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0), out=rpy[:, 1])
    np.arctan2(2 * (w * z + x * y), 1 - 2 * (yy + z * z), out=rpy[:, 2])
    return rpy


def wrap_angle(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


class YawFrame(NamedTuple):
    """The footprint frames of N bases (origin under the base, x along its heading, z from the ground), with the
    heading's cos and sin computed once for every conversion of a step."""

    xy: np.ndarray  # (N,2) base position, world
    cos: np.ndarray  # (N,) cos(yaw)
    sin: np.ndarray  # (N,) sin(yaw)

    @classmethod
    def of(cls, base_xy: np.ndarray, yaw: np.ndarray) -> YawFrame:
        return cls(base_xy, np.cos(yaw), np.sin(yaw))

    def points_from_world(self, p: np.ndarray) -> np.ndarray:
        """World points (N,K,3) -> footprint frame."""
        c, s = self.cos[:, None], self.sin[:, None]
        dx = p[..., 0] - self.xy[:, None, 0]
        dy = p[..., 1] - self.xy[:, None, 1]
        return np.stack([c * dx + s * dy, -s * dx + c * dy, p[..., 2]], axis=-1)

    def vectors_from_world(self, v: np.ndarray) -> np.ndarray:
        """World xy vectors (N,2) -> the yaw frame."""
        c, s = self.cos, self.sin
        return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)


def world_to_footprint(p: np.ndarray, base_xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """World points (N,K,3) -> footprint frame (origin under the base, yaw-aligned, z from the ground)."""
    return YawFrame.of(base_xy, yaw).points_from_world(p)


def footprint_to_world(p: np.ndarray, base_xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = c * p[..., 0] - s * p[..., 1] + base_xy[:, None, 0]
    y = s * p[..., 0] + c * p[..., 1] + base_xy[:, None, 1]
    return np.stack([x, y, p[..., 2]], axis=-1)


def rotate_yaw(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate world xy vectors (N,2) into the yaw frame."""
    return YawFrame(None, np.cos(yaw), np.sin(yaw)).vectors_from_world(v)
