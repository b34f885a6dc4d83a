"""Observation and action layouts per task: the one place that says what each vector holds, in order."""

from __future__ import annotations

from dataclasses import dataclass

from hilma.spec.observation import ObservationSpec
from hilma.spec.residual import BEZIER_PARAM_NAMES
from hilma.spec.robot import RobotSpec

NUM_SWING_PAIRS = 2  # trot: two diagonal pairs, each with its own Bezier curve
COMMAND_NAMES = ("vx_m_s", "vy_m_s", "yaw_rate_rad_s")


@dataclass(frozen=True)
class Layout:
    """An ordered list of named blocks; `size` is their total length."""

    blocks: tuple[tuple[str, int], ...]

    @property
    def size(self) -> int:
        return sum(n for _, n in self.blocks)

    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, n in self.blocks:
            out[name] = slice(start, start + n)
            start += n
        return out

    def names(self) -> list[str]:
        return [f"{b}[{i}]" if n > 1 else b for b, n in self.blocks for i in range(n)]


def proprio_blocks(robot: RobotSpec) -> tuple[tuple[str, int], ...]:
    nj = len(robot.joint_names)
    return (("attitude_rpy", 3), ("base_ang_vel", 3), ("joint_pos", nj), ("joint_vel", nj))


def goal_blocks() -> tuple[tuple[str, int], ...]:
    return (("bezier_params", NUM_SWING_PAIRS * len(BEZIER_PARAM_NAMES)), ("command", len(COMMAND_NAMES)))


def controller_actor_layout(robot: RobotSpec, obs: ObservationSpec) -> Layout:
    """Paper Sec. IV-B2/3: proprio o_k..o_{k-H}, actions a_{k-1}..a_{k-H}, (sin, cos) phase, goal."""
    nj = len(robot.joint_names)
    per_step = sum(n for _, n in proprio_blocks(robot))
    blocks = [("proprio_history", per_step * (obs.history_steps + 1))]
    if obs.history_steps:
        blocks.append(("action_history", nj * obs.history_steps))
    if obs.phase:
        blocks.append(("phase_sin_cos", 2))
    blocks += list(goal_blocks())
    return Layout(tuple(blocks))


def controller_privileged_layout(robot: RobotSpec) -> Layout:
    """Simulator state only the critic sees [choice]: helps value estimates, never used by the actor."""
    nlegs = len(robot.legs)
    return Layout(
        (
            ("base_lin_vel", 3),
            ("base_height", 1),
            ("foot_pos_footprint", 3 * nlegs),
            ("foot_ref_footprint", 3 * nlegs),
            ("foot_contact", nlegs),
            ("friction", 1),
        )
    )


def controller_action_layout(robot: RobotSpec) -> Layout:
    return Layout((("joint_target_offset", len(robot.joint_names)),))


def planner_action_layout() -> Layout:
    """The task-independent planner action (paper Sec. V-A1): Bezier points of both pairs + CPG command."""
    return Layout(goal_blocks())


def planner_common_blocks(obs: ObservationSpec) -> list[tuple[str, int]]:
    blocks = [("attitude_rpy", 3), ("base_ang_vel", 3)]
    if obs.phase:
        blocks.append(("phase_sin_cos", 2))
    return blocks


def planner_obs_layout(task, obs: ObservationSpec) -> Layout:
    """The observation layout of a planner for `task` (a PlannerTask spec)."""
    blocks = planner_common_blocks(obs)
    blocks += task.observation_blocks()
    return Layout(tuple(blocks))


def planner_critic_layout(task, obs: ObservationSpec) -> Layout:
    """What a PPO planner's critic sees besides the actor's observation: the task's privileged blocks where
    observation.privileged_critic (none otherwise)."""
    return Layout(tuple(task.critic_blocks()) if obs.privileged_critic else ())


def baseline_obs_layout(task, robot: RobotSpec, obs: ObservationSpec, reference: bool) -> Layout:
    """An end-to-end baseline's actor observation: what the task's planner observes of the task (its
    observation_blocks: robot pose, load, goal, ...), then the controller's proprioceptive and action history
    (attitude and angular velocity are in it); with `reference` (Motion Tracking) also what defines the nominal
    CPG reference: the phase (if observed) and the CPG command. No Bezier block: a baseline has no residual."""
    ctrl = dict(controller_actor_layout(robot, obs).blocks)
    blocks = list(task.observation_blocks()) + [("proprio_history", ctrl["proprio_history"])]
    if obs.history_steps:
        blocks.append(("action_history", ctrl["action_history"]))
    if reference:
        if obs.phase:
            blocks.append(("phase_sin_cos", 2))
        blocks.append(("command", len(COMMAND_NAMES)))
    return Layout(tuple(blocks))


def baseline_privileged_layout(robot: RobotSpec) -> Layout:
    """A baseline critic's extra inputs: the controller's privileged state, and the load's planar velocity."""
    return Layout(controller_privileged_layout(robot).blocks + (("load_vel", 2),))


def amp_state_layout(robot: RobotSpec) -> Layout:
    """One AMP discriminator state s (docs/facts.md#amp, AMP_for_hardware's get_amp_observations); the
    discriminator sees the transition (s_t, s_t+1)."""
    nj, nlegs = len(robot.joint_names), len(robot.legs)
    return Layout((("joint_pos", nj), ("foot_pos_base", 3 * nlegs), ("base_lin_vel_base", 3),
                   ("base_ang_vel_base", 3), ("joint_vel", nj), ("base_height", 1)))
