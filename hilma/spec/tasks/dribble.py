"""The Dribble task: dribble a ball at a commanded speed and direction (paper Sec. V)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from hilma.spec.base import NonNegFloat, PositiveFloat, PositiveInt, Probability, Range, rng
from hilma.spec.limits import MAX_HISTORY
from hilma.spec.reward import RewardTerm, term
from hilma.spec.tasks.base import TaskWithTerms


class DribbleTask(TaskWithTerms):
    """Dribble a ball at a commanded speed and direction (paper Sec. V; DribbleBot, docs/facts.md#dribble).

    The ball, its drag and the training perturbations (kicks, re-placements, a stale ball observation) are
    DribbleBot's; the perturbations are drawn at every controller step (50 Hz, DribbleBot's policy rate), so that
    their rates per second are DribbleBot's. Evaluation suites switch the perturbations off."""

    kind: Literal["dribble"] = "dribble"
    episode_length_s: PositiveFloat = 40.0
    ball_radius_m: PositiveFloat = 0.0889
    ball_mass_kg: PositiveFloat = Field(default=0.318, description="Nominal mass, scaled per episode by "
                                        "ball_mass_scale (DribbleBot: 0.16-0.25 kg).")
    ball_mass_scale: Range = rng(0.5, 0.8)
    ball_friction: PositiveFloat = Field(
        default=0.5, description="[choice] Sliding friction of the ball (DribbleBot does not say; a football on "
        "grass or carpet). Contacts use the larger of the pair's frictions, so the feet and floor decide it there.")
    drag_coefficient: Range = Field(default=rng(0.1, 0.8), description="c of F = -c v|v| (kg/m), per episode.")
    drag_resample_s: PositiveFloat = Field(default=15.0, description="c is drawn again this often (DribbleBot).")
    speed_m_s: Range = Field(default=rng(0.0, 1.0), description="Commanded ball speed: within the controller's "
                             "vx <= 1 m/s.")
    angle_rad: Range = Field(default=rng(-3.14159, 3.14159), description="Commanded ball direction, world frame.")
    command_resample_s: PositiveFloat = Field(default=7.0, description="A new command this often (DribbleBot).")
    position_history_steps: PositiveInt = Field(default=4, le=MAX_HISTORY,
                                                description="Planner steps of robot and ball positions observed.")
    kick_prob: Probability = Field(default=8e-4, description="Per controller step: the ball is kicked (DribbleBot).")
    kick_max_m_s: NonNegFloat = Field(default=0.3, description="A kick adds U(-max, max) to each of vx, vy.")
    replace_prob: Probability = Field(default=2e-4, description="Per controller step: the ball is placed anew "
                                      "(DribbleBot).")
    replace_within_m: PositiveFloat = Field(
        default=1.0, description="A re-placed ball lands at the robot + U(-d, d) in x and y ([choice]: DribbleBot's "
        "+-1 m, taken about the robot), redrawn while it would be within ball_clearance_m of the base.")
    ball_clearance_m: PositiveFloat = Field(
        default=0.4, description="[choice] Nearest a placed ball's centre comes to the base: outside the trunk and "
        "the feet (half trunk 0.19 m + the ball's radius + a margin).")
    observation_refresh_prob: Probability = Field(
        default=0.7, description="Per controller step the observed ball position is refreshed, else it keeps its "
        "last value (DribbleBot's detector).")
    ball_start_ahead_m: Range = Field(
        default=rng(0.4, 0.7), description="[choice] Episode start: the ball this far ahead of the base ...")
    ball_start_lateral_m: NonNegFloat = Field(default=0.2, description="... and within this to either side.")
    lose_ball_m: PositiveFloat = Field(
        default=2.0, description="[choice] A training episode ends (terminated: no reward after it) when the ball "
        "is farther than this from the base: a re-placed ball is at most 1.42 m away, so only a lost one is.")
    robot_frame_obs: bool = Field(
        default=True,
        description="[choice] Besides the paper's command (speed, world angle) and global heading, observe the "
        "commanded ball velocity in the robot's heading frame (the frame of the CPG commands): NavLoad's "
        "robot-frame observation was measured to learn much faster (NavLoadTask.robot_frame_obs). False: the "
        "paper's layout.",
    )
    rewards: dict[str, RewardTerm] = Field(
        default_factory=lambda: {
            # DribbleBot's ball_vel_norm, exp(-(s - |v_ball|)^2 / 0.5) (its exp(-2 (...)^2))
            "ball_speed": term(1.0, sigma_m2_s2=0.5),
            # DribbleBot's ball_vel_angle, 1 - (wrap(theta - angle(v_ball)) / pi)^2
            "ball_angle": term(1.0),
            # the paper's r_close = exp(-sigma_ball d_ball). [choice] weights (1, 1, 0.5) and sigma 2 per metre:
            # docs/facts.md#dribble
            "close_ball": term(0.5, sigma_per_m=2.0),
        }
    )

    def observation_blocks(self) -> list[tuple[str, int]]:
        """Paper Sec. V-A3: the ball's position relative to the robot, the robot's global heading, the commanded
        ball speed and angle, a history of robot and ball positions (no velocity estimate).

        [choice] Positions are egocentric: relative to the robot's current position, in its current heading
        frame (the frame an onboard camera sees the ball in; the heading block relates it to the world). The
        ball's at the last H planner steps (newest first: the first is its position relative to the robot now),
        the robot's own at the H steps before now; the angle as (sin, cos), so that it has no jump at +-pi."""
        h = self.position_history_steps
        blocks = [("ball_pos_history", 2 * h), ("robot_pos_history", 2 * h), ("heading_sin_cos", 2),
                  ("ball_command", 3)]
        if self.robot_frame_obs:
            blocks.append(("ball_command_heading_frame", 2))
        return blocks

    def critic_blocks(self) -> list[tuple[str, int]]:
        """[choice] What the critic sees besides the actor's observation (observation.privileged_critic): the
        drag coefficient and ball mass (DribbleBot's critic sees c), the ball's and the base's planar velocity
        and the ball's true (fresh, noise-free) position, in the heading frame."""
        return [("drag_coefficient", 1), ("ball_mass_kg", 1), ("ball_vel_heading_frame", 2),
                ("base_vel_heading_frame", 2), ("ball_true_pos_heading_frame", 2)]

    def world(self) -> str:
        return "ball:sphere"
