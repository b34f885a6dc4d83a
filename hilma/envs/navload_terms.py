"""The NavLoad reward terms (paper Sec. V-A4) and success test: plain functions of one planner step."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class NavLoadState:
    load_goal_dist: np.ndarray  # (N,) d_k: load centre to goal, metres
    prev_load_goal_dist: np.ndarray  # (N,) d_{k-1}
    robot_load_dist: np.ndarray  # (N,) robot base to load centre, planar
    prev_robot_load_dist: np.ndarray | None = field(default=None, kw_only=True)  # (N,) the same a step before
    # (N,) bool: the episode ends this step with the load at rest after entering the success disc (end_at_rest)
    ended_at_rest: np.ndarray | None = field(default=None, kw_only=True)


def move_load(s: NavLoadState) -> np.ndarray:
    """r_move_load = d_{k-1} - d_k: how much closer the load got to the goal this step."""
    return s.prev_load_goal_dist - s.load_goal_dist


def close_load(s: NavLoadState, sigma_per_m: float) -> np.ndarray:
    """r_close = exp(-sigma_load * d_load): stay near the load."""
    return np.exp(-sigma_per_m * s.robot_load_dist)


def approach_load(s: NavLoadState, sigma_per_m: float) -> np.ndarray:
    """exp(-sigma d_load,k) - exp(-sigma d_load,k-1): close_load as a potential difference (Ng et al. 1999), the
    same pull toward the load with no reward for staying, so ending an episode (end_at_rest) forgoes nothing."""
    if s.prev_robot_load_dist is None:
        return np.zeros_like(s.robot_load_dist)
    return np.exp(-sigma_per_m * s.robot_load_dist) - np.exp(-sigma_per_m * s.prev_robot_load_dist)


def near_goal(s: NavLoadState, sigma_m: float) -> np.ndarray:
    """exp(-(d_k / sigma)^2): the load is at the goal, not on the way to it. Paid every planner step, so it
    pays to bring the load to the centre and leave it there rather than push it through the goal."""
    return np.exp(-np.square(s.load_goal_dist / sigma_m))


def rest_at_goal(s: NavLoadState, sigma_m: float) -> np.ndarray:
    """exp(-(d_k / sigma)^2) once, at the step an episode ends with the load at rest (NavLoadTask.end_at_rest):
    where the load is left counts, as it does for an evaluation attempt."""
    if s.ended_at_rest is None:
        return np.zeros_like(s.load_goal_dist)
    return np.where(s.ended_at_rest, np.exp(-np.square(s.load_goal_dist / sigma_m)), 0.0)


REWARD_TERMS = {f.__name__: f for f in (move_load, close_load, approach_load, near_goal, rest_at_goal)}


def success(load_goal_dist: np.ndarray, radius_m: float) -> np.ndarray:
    """The load centre is inside the goal disc."""
    return load_goal_dist <= radius_m
