"""Left-right mirror of planner observations, critic inputs and actions, as signed permutations over `spaces` layouts.

The mirror reflects the world across its x-z plane (y -> -y). The Go1 model, the trot, NavLoad's goal
distribution, Dribble's command distribution (angles symmetric about 0) and both tasks' rewards are symmetric
under it; the maps below are exact for observations and actions.
The dynamics are only as symmetric as the frozen controller (a learned policy, not mirror-equivariant), so
a mirrored transition is an approximate one (BENCHMARKS.md, "NavLoad trials", measures how approximate).
Mirroring swaps left and right legs: FL <-> FR and RL <-> RR, i.e. diagonal pair 0 (FL, RR) <-> pair 1
(FR, RL). The pairs swing half a gait cycle apart, so the mirrored gait phase is phi + pi.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from hilma.compile import spaces
from hilma.errors import NotImplementedInHilma
from hilma.gait.go1 import TROT_PHASE_OFFSETS
from hilma.spec.gait import GaitSpec
from hilma.spec.observation import ObservationSpec
from hilma.spec.residual import BEZIER_PARAM_NAMES, ResidualSpec

# Per-element signs of each block under y -> -y (vectors: (x, +), (y, -); yaw and yaw rates flip; roll flips).
_PLANAR = (1.0, -1.0)
_OBS_BLOCK_SIGNS = {
    "attitude_rpy": (-1.0, 1.0, -1.0),
    "base_ang_vel": (-1.0, 1.0, -1.0),
    "phase_sin_cos": (-1.0, -1.0),  # phi + pi
    "robot_pose": (1.0, -1.0, -1.0, 1.0),  # x, y, sin yaw, cos yaw
    "load_pos": _PLANAR,
    "goal_pos": _PLANAR,
    "load_minus_robot_heading_frame": _PLANAR,
    "goal_minus_load_heading_frame": _PLANAR,
    "load_motion_heading_frame": _PLANAR,  # one (x, y) per history step (_PER_STEP_PLANAR_BLOCKS)
    # Dribble (DribbleTask.observation_blocks, critic_blocks)
    "ball_pos_history": _PLANAR,
    "robot_pos_history": _PLANAR,
    "heading_sin_cos": (-1.0, 1.0),  # sin yaw, cos yaw
    "ball_command": (1.0, -1.0, 1.0),  # speed, sin angle, cos angle
    "ball_command_heading_frame": _PLANAR,
    "drag_coefficient": (1.0,),
    "ball_mass_kg": (1.0,),
    "ball_vel_heading_frame": _PLANAR,
    "base_vel_heading_frame": _PLANAR,
    "ball_true_pos_heading_frame": _PLANAR,
}
# H planar vectors each, the block's signs repeated H times
_PER_STEP_PLANAR_BLOCKS = {"load_motion_heading_frame", "ball_pos_history", "robot_pos_history"}
MIRRORED_TASKS = ("navload", "dribble")
_BEZIER_SIGNS = tuple(-1.0 if name.endswith("_y") else 1.0 for name in BEZIER_PARAM_NAMES)
_COMMAND_SIGNS = (1.0, -1.0, -1.0)  # vx, vy, yaw rate


@dataclass(frozen=True)
class SignedPermutation:
    """y[..., i] = sign[i] * x[..., index[i]]; an involution for a mirror (applying it twice is the identity)."""

    index: np.ndarray
    sign: np.ndarray

    def __call__(self, x):
        if isinstance(x, torch.Tensor):
            return (x[..., torch.as_tensor(self.index, device=x.device)]
                    * torch.as_tensor(self.sign, dtype=x.dtype, device=x.device))
        return np.asarray(x)[..., self.index] * self.sign.astype(np.asarray(x).dtype, copy=False)


def planner_obs_mirror(task, obs: ObservationSpec) -> SignedPermutation:
    """The mirror of `spaces.planner_obs_layout(task, obs)` (NavLoad, Dribble: layouts with no per-leg blocks)."""
    _check_mirrored(task)
    return layout_mirror(spaces.planner_obs_layout(task, obs), "observation")


def planner_critic_mirror(task, obs: ObservationSpec) -> SignedPermutation:
    """The mirror of a PPO planner critic's privileged blocks, `spaces.planner_critic_layout(task, obs)`."""
    _check_mirrored(task)
    return layout_mirror(spaces.planner_critic_layout(task, obs), "critic")


def _check_mirrored(task) -> None:
    if task.kind not in MIRRORED_TASKS:
        raise NotImplementedInHilma(f"no left-right mirror of {task.kind} observations is built "
                                    f"(built: {', '.join(MIRRORED_TASKS)})")
    if task.kind == "dribble" and not np.isclose(task.angle_rad.low, -task.angle_rad.high):
        raise NotImplementedInHilma("the left-right mirror needs the Dribble command angles symmetric about zero "
                                    f"(angle_rad {task.angle_rad.low}..{task.angle_rad.high})")
    if not np.allclose(np.sort(TROT_PHASE_OFFSETS)[[0, -1]], (0.0, np.pi)):
        raise NotImplementedInHilma("the phase mirror assumes a trot (pairs half a cycle apart)")


def layout_mirror(layout: spaces.Layout, what: str) -> SignedPermutation:
    """The signed permutation of a layout whose blocks each mirror in place (_OBS_BLOCK_SIGNS)."""
    unknown = [name for name, _ in layout.blocks if name not in _OBS_BLOCK_SIGNS]
    if unknown:
        raise NotImplementedInHilma(f"no mirror for {what} block(s) {', '.join(unknown)}")
    signs: list[float] = []
    for name, n in layout.blocks:
        block = _OBS_BLOCK_SIGNS[name] * (n // 2 if name in _PER_STEP_PLANAR_BLOCKS else 1)
        if len(block) != n:
            raise ValueError(f"{what} block {name}: {n} values, its mirror has {len(block)} signs")
        signs += block
    return SignedPermutation(np.arange(layout.size), np.asarray(signs))


def planner_action_mirror(residual: ResidualSpec, gait: GaitSpec) -> SignedPermutation:
    """The mirror of the planner action in [-1, 1]^17: pairs swapped, y parts negated, vy and yaw rate negated.

    Negating a normalised action negates the physical value only where the range is symmetric about zero.
    """
    ranges = {f"residual.{n}": getattr(residual, n) for n in BEZIER_PARAM_NAMES if n.endswith("_y")}
    ranges.update({"gait.vy_m_s": gait.vy_m_s, "gait.yaw_rate_rad_s": gait.yaw_rate_rad_s})
    asymmetric = [name for name, r in ranges.items() if not np.isclose(r.low, -r.high)]
    if asymmetric:
        raise NotImplementedInHilma(f"the left-right mirror needs {', '.join(asymmetric)} symmetric about zero")
    k = len(BEZIER_PARAM_NAMES)
    index = np.concatenate([np.arange(k, 2 * k), np.arange(k), 2 * k + np.arange(3)])
    assert len(index) == spaces.planner_action_layout().size
    return SignedPermutation(index, np.asarray(_BEZIER_SIGNS * 2 + _COMMAND_SIGNS))
