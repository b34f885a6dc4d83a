"""Quadratic drag on a free body's planar velocity, applied at every physics step (DribbleBot's ball drag)."""

from __future__ import annotations

import numpy as np


def planar_drag_force(vel_xy: np.ndarray, coefficient: np.ndarray) -> np.ndarray:
    """DribbleBot's drag (docs/facts.md#dribble): F = -c v |v| on each of x and y, world frame. vel_xy (N, 2)
    m/s, coefficient (N,) kg/m -> (N, 2) N."""
    return -np.asarray(coefficient)[:, None] * vel_xy * np.abs(vel_xy)


class PlanarDrag:
    """A BatchedSim substep force (BatchedSim.set_substep_force): planar_drag_force on `body`, whose free joint's
    linear velocity is qvel[dof:dof + 2], with one coefficient per env (`coefficient`, written by its owner)."""

    def __init__(self, body: int, dof: int, num_envs: int):
        self.body, self.dof = body, dof
        self.coefficient = np.zeros(num_envs)

    def __call__(self, qvel: np.ndarray, xfrc: np.ndarray) -> None:
        xfrc[:, self.body, :2] = planar_drag_force(qvel[:, self.dof:self.dof + 2], self.coefficient)
