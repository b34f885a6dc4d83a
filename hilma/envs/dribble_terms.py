"""The Dribble reward terms (paper Sec. V-A4, DribbleBot's forms) and the ball-direction measures that the reward
and the evaluation share: plain functions of one planner step."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hilma.envs.frames import wrap_angle
from hilma.spec.residual import BEZIER_PARAM_NAMES


@dataclass
class DribbleState:
    ball_vel_xy: np.ndarray  # (N,2) the ball's mean velocity over the planner step (its displacement / the step's time)
    command_speed: np.ndarray  # (N,) commanded ball speed, m/s
    command_angle: np.ndarray  # (N,) commanded ball direction, world frame, rad
    robot_ball_dist: np.ndarray  # (N,) base to ball centre, planar, m
    robot_to_ball_xy: np.ndarray | None = field(default=None, kw_only=True)  # (N,2) base to ball centre, world, m
    robot_yaw: np.ndarray | None = field(default=None, kw_only=True)  # (N,) the base's heading, world frame, rad
    robot_vel_xy: np.ndarray | None = field(default=None, kw_only=True)  # (N,2) the base's mean velocity over the step
    residual: np.ndarray | None = field(default=None, kw_only=True)  # (N,2,7) the step's Bezier points, both pairs


def ball_direction(vel_xy: np.ndarray) -> np.ndarray:
    """(N,) the direction of the ball's planar velocity, world frame, rad."""
    return np.arctan2(vel_xy[:, 1], vel_xy[:, 0])


def direction_error(vel_xy: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(N,) |wrap(angle(v_ball) - theta)| in [0, pi], rad."""
    return np.abs(wrap_angle(ball_direction(vel_xy) - angle))


def moving(vel_xy: np.ndarray, l1_m_s: float) -> np.ndarray:
    """(N,) whether the ball's direction counts: |v_x| + |v_y| >= l1_m_s (the paper's Fig. 5 filter)."""
    return np.abs(vel_xy).sum(axis=1) >= l1_m_s


def ball_speed(s: DribbleState, sigma_m2_s2: float) -> np.ndarray:
    """exp(-(s_cmd - |v_ball|)^2 / sigma): DribbleBot's ball_vel_norm (sigma 0.5)."""
    return np.exp(-np.square(s.command_speed - np.linalg.norm(s.ball_vel_xy, axis=1)) / sigma_m2_s2)


def ball_velocity(s: DribbleState, sigma_m2_s2: float) -> np.ndarray:
    """exp(-|v_cmd - v_ball|^2 / sigma): DribbleBot's ball_vel, the velocity vector's error, so that a direction
    miss costs in proportion to the commanded speed (ball_angle's 1 - (err/pi)^2 is nearly flat near 0: a 30 deg
    miss costs it 3%)."""
    cmd = s.command_speed[:, None] * np.stack([np.cos(s.command_angle), np.sin(s.command_angle)], axis=1)
    return np.exp(-np.sum(np.square(cmd - s.ball_vel_xy), axis=1) / sigma_m2_s2)


def ball_angle(s: DribbleState) -> np.ndarray:
    """1 - (wrap(theta_cmd - angle(v_ball)) / pi)^2: DribbleBot's ball_vel_angle (1 along the command, 0 against)."""
    return 1.0 - np.square(direction_error(s.ball_vel_xy, s.command_angle) / np.pi)


def ball_angle_gauss(s: DribbleState, sigma_rad: float, min_speed_m_s: float) -> np.ndarray:
    """[choice] exp(-(wrap(theta_cmd - angle(v_ball)) / sigma)^2) while the command moves the ball (s_cmd >=
    min_speed_m_s): a direction term whose cost does not shrink with the commanded speed (ball_velocity's does) and
    is steep near 0 (ball_angle's is flat there). 0 while the ball stands still under such a command
    (|v_x| + |v_y| < min_speed_m_s, the evaluation's filter); 1 under a slower command (no direction to track)."""
    return _direction_gauss(s.ball_vel_xy, s, sigma_rad, min_speed_m_s)


def robot_walk_angle(s: DribbleState, sigma_rad: float, min_speed_m_s: float) -> np.ndarray:
    """[choice] ball_angle_gauss's form on the robot's own velocity over the planner step: walk where the ball is to
    go. The ball follows the robot, and the robot's direction answers the planner's CPG command at once, where the
    ball's answers it only through contacts (planners that faced the command crabbed to one side and sent the ball
    there; BENCHMARKS.md, "The Dribble planner walks right of where it faces"). 0 for a robot standing still under a
    moving command; 1 under a slower command."""
    return _direction_gauss(s.robot_vel_xy, s, sigma_rad, min_speed_m_s)


def _direction_gauss(vel_xy: np.ndarray, s: DribbleState, sigma_rad: float, min_speed_m_s: float) -> np.ndarray:
    err = direction_error(vel_xy, s.command_angle)
    tracked = np.where(moving(vel_xy, min_speed_m_s), np.exp(-np.square(err / sigma_rad)), 0.0)
    return np.where(s.command_speed >= min_speed_m_s, tracked, 1.0)


LATERAL_POINTS = [i for i, name in enumerate(BEZIER_PARAM_NAMES) if name.endswith("_y")]


def residual_lateral_offset(s: DribbleState, sigma_m: float) -> np.ndarray:
    """[choice] exp(-(mean lateral Bezier point / sigma)^2), the mean over both diagonal pairs' lateral points (p0_y,
    p1_y, p2_y): 1 for swing curves that land the feet beside the nominal trot on average, whatever each curve does on
    its own. A planner that set every lateral point to one side walked sideways at slow speeds and sent the ball that
    way (BENCHMARKS.md, "The Dribble planner walks right of where it faces")."""
    mean = s.residual[:, :, LATERAL_POINTS].mean(axis=(1, 2))
    return np.exp(-np.square(mean / sigma_m))


def close_ball(s: DribbleState, sigma_per_m: float) -> np.ndarray:
    """r_close = exp(-sigma_ball * d_ball): stay near the ball (paper Sec. V-A4)."""
    return np.exp(-sigma_per_m * s.robot_ball_dist)


def robot_ball_yaw(s: DribbleState, sigma: float) -> np.ndarray:
    """exp(-sigma ((1 - u . c) + (1 - u . h))): DribbleBot's dribbling_robot_ball_yaw, with u the unit vector from
    the base to the ball, c the commanded direction's and h the robot's heading's. 1 with the robot behind the ball
    as the command sees it and facing it; a robot pushing the ball sideways (u . h = 0) gets at most exp(-sigma).
    The command's angle counts at any commanded speed (DribbleBot's unit vector of a zero command is 0/0)."""
    u = s.robot_to_ball_xy / np.maximum(np.linalg.norm(s.robot_to_ball_xy, axis=1, keepdims=True), 1e-6)
    behind = u[:, 0] * np.cos(s.command_angle) + u[:, 1] * np.sin(s.command_angle)
    facing = u[:, 0] * np.cos(s.robot_yaw) + u[:, 1] * np.sin(s.robot_yaw)
    return np.exp(-sigma * ((1.0 - behind) + (1.0 - facing)))


REWARD_TERMS = {f.__name__: f for f in (ball_speed, ball_velocity, ball_angle, ball_angle_gauss, robot_walk_angle,
                                        residual_lateral_offset, close_ball, robot_ball_yaw)}
