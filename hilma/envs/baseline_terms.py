"""The end-to-end baselines' reward terms (docs/facts.md#baselines): legged_gym's set for Reward Shaping, AMP's
task terms, Motion Tracking's nominal-CPG toe tracking, and the heuristic command they track.

Every term is a plain function of one policy step's `BaselineState`; weights are per policy step (legged_gym's
per-second scales x 0.02 s, in hilma.spec.algorithm). The terms legged_gym and the controller compute alike are the
controller's functions (hilma.envs.locomotion_terms), the task's are NavLoad's (hilma.envs.navload_terms): one
definition each. A BaselineState is both a LocoState and a NavLoadState, so those functions read it as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hilma.envs import locomotion_terms as loco
from hilma.envs import navload_terms as navload
from hilma.envs.frames import wrap_angle


@dataclass
class BaselineState(loco.LocoState, navload.NavLoadState):
    """One policy step of N envs (numpy, SI units): the controller's LocoState and NavLoad's state, plus what
    legged_gym's terms read."""

    joint_pos: np.ndarray  # (N,12)
    joint_vel: np.ndarray  # (N,12)
    joint_acc: np.ndarray  # (N,12) (q_dot - q_dot_prev) / dt
    default_joint_pos: np.ndarray  # (12,)
    joint_range: np.ndarray  # (12,2) hard limits
    projected_gravity: np.ndarray  # (N,3) gravity's direction in the base frame
    feet_first_contact: np.ndarray  # (N,4) bool: a foot touched down this step (legged_gym's contact filter)
    feet_air_time: np.ndarray  # (N,4) its time in the air, incremented by this step (0 where no touchdown)
    leg_collisions: np.ndarray  # (N,K) bool: thigh/calf geoms touching the floor


# ---------------------------------------------------------------- legged_gym's terms not already the controller's


def orientation(s: BaselineState) -> np.ndarray:
    """legged_gym: |g_xy|^2, gravity in the base frame (the controller's roll^2 + pitch^2 for small angles)."""
    g = s.projected_gravity
    return g[:, 0] ** 2 + g[:, 1] ** 2


def dof_vel(s: BaselineState) -> np.ndarray:
    return np.sum(s.joint_vel ** 2, axis=1)


def dof_acc(s: BaselineState) -> np.ndarray:
    return np.sum(s.joint_acc ** 2, axis=1)


def _command_moves(s: BaselineState, min_command_m_s: float) -> np.ndarray:
    return np.linalg.norm(s.command[:, :2], axis=1) > min_command_m_s


def feet_air_time(s: BaselineState, target_s: float, min_command_m_s: float) -> np.ndarray:
    """legged_gym: sum over feet touching down this step of (air time - target); 0 unless |cmd_xy| > min."""
    rew = np.sum((s.feet_air_time - target_s) * s.feet_first_contact, axis=1)
    return rew * _command_moves(s, min_command_m_s)


def collision(s: BaselineState) -> np.ndarray:
    """legged_gym: the number of penalised bodies in contact. [choice] Thigh and calf geoms on the floor only:
    legged_gym's flat ground has nothing else to touch, and here pushing the load with the legs is the task."""
    return np.sum(s.leg_collisions, axis=1).astype(np.float64)


def stand_still(s: BaselineState, min_command_m_s: float) -> np.ndarray:
    """legged_gym: sum |q - q0| while the command is (near) zero."""
    return np.sum(np.abs(s.joint_pos - s.default_joint_pos), axis=1) * ~_command_moves(s, min_command_m_s)


def dof_pos_limits(s: BaselineState, soft_ratio: float) -> np.ndarray:
    """legged_gym: the overshoot past soft limits (the middle soft_ratio of each joint's range), summed."""
    mid = s.joint_range.mean(axis=1)
    half = 0.5 * (s.joint_range[:, 1] - s.joint_range[:, 0]) * soft_ratio
    low, high = mid - half, mid + half
    return np.sum(np.clip(low - s.joint_pos, 0.0, None) + np.clip(s.joint_pos - high, 0.0, None), axis=1)


REWARD_TERMS = {
    # legged_gym's names; the controller's functions where the formula is the same
    "tracking_lin_vel": loco.base_velocity_tracking,  # exp(-|cmd_xy - v_xy|^2 / sigma)
    "tracking_ang_vel": loco.yaw_rate_tracking,  # exp(-(cmd_yaw - w_z)^2 / sigma)
    "lin_vel_z": loco.lin_vel_z,
    "ang_vel_xy": loco.ang_vel_xy,
    "orientation": orientation,
    "torques": loco.torques,
    "dof_vel": dof_vel,
    "dof_acc": dof_acc,
    "base_height": loco.base_height,
    "feet_air_time": feet_air_time,
    "collision": collision,
    "action_rate": loco.action_rate,
    "stand_still": stand_still,
    "dof_pos_limits": dof_pos_limits,
    # Motion Tracking: the controller's toe tracking, against the nominal CPG (no Bezier residual)
    "foot_tracking": loco.foot_tracking,
}

# The task's terms, as the task's own module defines them (a spec's task.rewards names them).
TASK_TERMS = navload.REWARD_TERMS
# [choice] Task weights are per planner step (one swing, T_g/2 = 0.25 s); a baseline steps at 50 Hz. A term that
# telescopes (move_load: d_{k-1} - d_k; approach_load, a potential difference) sums to the same over an episode at
# any rate and keeps its weight, as does one paid once an episode (rest_at_goal); the others are paid every step
# and are scaled by policy_dt / swing period, so that an episode pays the baseline the same task reward per second
# as it pays the planner.
UNSCALED_TASK_TERMS = frozenset({"move_load", "approach_load", "rest_at_goal"})


def task_weight_scale(name: str, policy_dt_s: float, planner_step_s: float) -> float:
    return 1.0 if name in UNSCALED_TASK_TERMS else policy_dt_s / planner_step_s


def projected_gravity(rpy: np.ndarray) -> np.ndarray:
    """(N,3) the unit gravity vector in the base frame of ZYX Euler angles rpy: R^T (0, 0, -1)."""
    r, p = rpy[:, 0], rpy[:, 1]
    return np.stack([np.sin(p), -np.cos(p) * np.sin(r), -np.cos(p) * np.cos(r)], axis=1)


# ---------------------------------------------------------------- the heuristic command


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distance of points p from the segments a-b (all (N,2))."""
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(a + t[:, None] * ab - p, axis=1)


def toward_load_command(robot_xy: np.ndarray, yaw: np.ndarray, load_xy: np.ndarray, goal_xy: np.ndarray, *,
                        behind_load_m: float, switch_radius_m: float, clearance_m: float, detour_m: float,
                        stop_m: float,
                        approach_speed_m_s: float, push_speed_m_s: float, slow_down_m: float,
                        position_gain_per_s: float, heading_gain_per_s: float, low: np.ndarray,
                        high: np.ndarray) -> np.ndarray:
    """[choice] A base command (N,3) = (vx, vy, yaw rate) in the robot's heading frame, a function of the state
    alone: walk to the point P `behind_load_m` behind the load on the line from the goal through the load, facing
    where it walks (by a waypoint `detour_m` beside the load, on the robot's side, while the straight way to P
    passes within `clearance_m` of the load's centre); once within `switch_radius_m` of P, push the load toward
    the goal, facing the goal direction, at a speed falling linearly to 0 over the last `slow_down_m` to the goal
    (and a pull back onto P); with the load within `stop_m` of the goal, stand still. Speeds are P-gains capped at the approach speed; the yaw rate is legged_gym's
    heading command; all clipped to the gait's command ranges [low, high]."""
    to_goal = goal_xy - load_xy
    dist = np.linalg.norm(to_goal, axis=1)
    u = to_goal / np.maximum(dist, 1e-6)[:, None]
    behind = load_xy - behind_load_m * u
    err = behind - robot_xy
    pushing = np.linalg.norm(err, axis=1) <= switch_radius_m
    # A detour beside the load when the straight way to P runs through it.
    normal = np.stack([-u[:, 1], u[:, 0]], axis=1)
    side = np.where(np.sum((robot_xy - load_xy) * normal, axis=1) >= 0, 1.0, -1.0)
    blocked = ~pushing & (_segment_distance(load_xy, robot_xy, behind) < clearance_m)
    target = np.where(blocked[:, None], load_xy + detour_m * side[:, None] * normal, behind)
    to_target = target - robot_xy
    approach = position_gain_per_s * to_target
    speed = np.linalg.norm(approach, axis=1)
    approach *= (np.minimum(speed, approach_speed_m_s) / np.maximum(speed, 1e-9))[:, None]
    push = (push_speed_m_s * np.clip(dist / slow_down_m, 0.0, 1.0))[:, None] * u + position_gain_per_s * err
    v_world = np.where(pushing[:, None], push, approach)
    heading = np.where(pushing, np.arctan2(u[:, 1], u[:, 0]), np.arctan2(to_target[:, 1], to_target[:, 0]))
    c, s = np.cos(yaw), np.sin(yaw)
    cmd = np.stack([c * v_world[:, 0] + s * v_world[:, 1], -s * v_world[:, 0] + c * v_world[:, 1],
                    heading_gain_per_s * wrap_angle(heading - yaw)], axis=1)
    cmd[dist <= stop_m] = 0.0
    return np.clip(cmd, low, high)
