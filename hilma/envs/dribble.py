"""The Dribble planner env: a planner sets Bezier points + CPG command; a frozen controller walks and dribbles a ball
that tracks a commanded speed and direction. An rsl-rl VecEnv (PPO steps the whole batch at once)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from hilma.compile import spaces
from hilma.envs import dribble_terms as terms
from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.envs.frames import quat_to_rpy, rotate_yaw
from hilma.envs.planner_step import GoalMap, PPOPlannerEnv, common_observation, run_swing_phase
from hilma.envs.recording import AttemptRecorder
from hilma.envs.streams import PerEnvStreams
from hilma.learn.controller_policy import ControllerPolicy
from hilma.sim.drag import PlanarDrag
from hilma.sim.scene import SceneObject
from hilma.spec.experiment import PLANNER_RANDOMIZATION, TRAIN_DOMAIN
from hilma.spec.gait import GaitSpec
from hilma.spec.job import JobSpec
from hilma.spec.observation import ObservationSpec
from hilma.spec.randomization import RandomizationSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.suite import DribbleSuiteBase
from hilma.spec.tasks.dribble import DribbleTask
from hilma.storage import array_state, rng_state, set_rng_state, state_array

BALL = "ball"
EPISODE_STREAM = 7923  # protocol envs: env i's commands and ball detection noise are seeded by (seed, this, i)
TORSIONAL_FRICTION = 0.005  # MuJoCo's default (the ball's condim 6 only)


@dataclass(frozen=True)
class DribbleDomain:
    """Where the planner dribbles: the training sim (ball mass and drag drawn per episode from the task's ranges),
    or a suite's gazebo-like physics (fixed ball, rolling resistance, a noisy ball detection)."""

    name: str
    sim: SimSpec
    ball_radius_m: float
    ball_friction: float
    ball_mass_kg: float | None = None  # None: the task's nominal mass x U(ball_mass_scale), per episode
    drag_coefficient: float | None = None  # None: U(task.drag_coefficient), per episode (and every drag_resample_s)
    rolling_friction_m: float = 0.0  # > 0: the ball's contacts have rolling friction (condim 6)
    position_noise_m: float = 0.0  # std of the noise on each observed ball position
    explicit_pd: bool = False
    zero_torque_speed_rad_s: tuple[float, ...] | None = None
    stall_torque_scale: float = 1.0
    latency_s: float = 0.0

    @classmethod
    def training(cls, sim: SimSpec, task: DribbleTask) -> "DribbleDomain":
        return cls(TRAIN_DOMAIN, sim, task.ball_radius_m, task.ball_friction)

    @classmethod
    def of_suite(cls, suite: DribbleSuiteBase, spec: JobSpec, task: DribbleTask) -> "DribbleDomain":
        """A suite's domain: the planner job `spec`'s training sim (suite.physics None), or the suite's physics."""
        p = suite.physics
        if p is None:
            return cls.training(spec.sim, task)
        return cls(p.name, p.sim, p.ball_radius_m, task.ball_friction, ball_mass_kg=p.ball_mass_kg,
                   drag_coefficient=p.ball_drag_coefficient, rolling_friction_m=p.ball_rolling_friction_m,
                   position_noise_m=p.ball_position_noise_m, explicit_pd=p.explicit_pd,
                   zero_torque_speed_rad_s=p.zero_torque_speed(), stall_torque_scale=p.motor.stall_torque_scale,
                   latency_s=p.action_latency_s)

    def ball_object(self, nominal_mass_kg: float) -> SceneObject:
        rolling = self.rolling_friction_m > 0
        return SceneObject(name=BALL, shape="sphere", size=(self.ball_radius_m,),
                           mass=self.ball_mass_kg or nominal_mass_kg, pos=(0.5, 0.0, self.ball_radius_m + 0.001),
                           friction=(self.ball_friction, TORSIONAL_FRICTION, self.rolling_friction_m),
                           condim=6 if rolling else 3, rgba=(0.95, 0.95, 0.95, 1.0))


@dataclass(frozen=True)
class DribbleEpisode:
    """One fixed start (an evaluation protocol's): the robot at the origin with this yaw, the ball at `ball_offset_m`
    in the robot's heading frame, and the ball's mass and drag for the whole episode."""

    robot_yaw: float
    ball_offset_m: tuple[float, float]
    ball_mass_kg: float
    drag_coefficient: float


# A fixed command over time (the U-turn): (start s, speed m/s, world direction rad) of each segment.
Schedule = tuple[tuple[float, float, float], ...]


class DribbleEnv(PPOPlannerEnv):
    """Batched Dribble planner env. Actions in [-1, 1]^17 map linearly onto the residual and command ranges.

    `training`: DribbleBot's perturbations (kicks, re-placements, a stale ball observation, the drag drawn again
    every drag_resample_s) and the end of an episode that lost the ball; evaluation protocols switch them off.
    `episodes` (an evaluation protocol's, one env each): every env draws its random numbers (commands, the ball
    detector's noise, the controller env's) from streams of its own, so an episode that falls and restarts never
    shifts another's; without them one generator serves the batch (training; pretrained:dribble was trained so)."""

    device = "cpu"  # rsl-rl reads env.device; the env is numpy on the CPU

    def __init__(self, *, robot: RobotSpec, gait: GaitSpec, residual: ResidualSpec, task: DribbleTask,
                 observation: ObservationSpec, controller: JobSpec,
                 controller_policy: Callable[[torch.Tensor], torch.Tensor], domain: DribbleDomain,
                 num_envs: int = 1, seed: int = 0, randomization: RandomizationSpec | None = None,
                 training: bool = True, episode_length_s: float | None = None,
                 episodes: list[DribbleEpisode] | None = None, schedule: Schedule | None = None):
        self.task, self.domain, self.observation = task, domain, observation
        self.num_envs = n = num_envs
        self.training = training
        self.rng = np.random.default_rng(seed + 5003)
        self.streams = PerEnvStreams(seed, EPISODE_STREAM, n) if episodes is not None else None
        self.policy = controller_policy
        self.episodes, self.schedule = episodes, schedule
        self.next_episode = 0
        self._ready = False  # the controller env's constructor resets once before this env is set up
        self.ctrl = ControllerEnv(ControllerEnvConfig.for_job(
            controller, n, robot=robot, sim=domain.sim, gait=gait, residual=residual, task=controller.stage.task,
            randomization=randomization or PLANNER_RANDOMIZATION, seed=seed,
            objects=(domain.ball_object(task.ball_mass_kg),), explicit_pd=domain.explicit_pd,
            zero_torque_speed_rad_s=domain.zero_torque_speed_rad_s, stall_torque_scale=domain.stall_torque_scale,
            latency_s=domain.latency_s, resample_goals=False, shared_clock=True, place_objects=self._place,
            per_env_models=True, per_env_streams=episodes is not None))
        m = self.ctrl.model
        jid = m.joint(f"{BALL}_root").id
        self.ball_body = m.body(BALL).id
        self.ball_qpos, self.ball_dof = int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid])
        self.drag = PlanarDrag(self.ball_body, self.ball_dof, n)
        self.ctrl.sim.set_substep_force(self.drag)
        self.action_to_goal = GoalMap(self.ctrl.cfg.residual, self.ctrl.cfg.gait)
        self.obs_layout = spaces.planner_obs_layout(task, observation)
        self.critic_layout = spaces.planner_critic_layout(task, observation)
        self.obs_dim, self.act_dim = self.obs_layout.size, spaces.planner_action_layout().size
        self.num_actions = self.act_dim
        self.dt_ctrl = self.ctrl.dt
        self.swing_period = gait.swing_period_s
        self.max_ctrl_steps = math.ceil(self.swing_period / self.dt_ctrl) + 1
        self.max_episode_length = int(math.ceil((episode_length_s or task.episode_length_s) / self.swing_period))
        self.cfg = {"task": task.model_dump(mode="json"), "domain": domain.name}  # what rsl-rl's logger keeps
        h = task.position_history_steps
        self.steps = np.zeros(n, dtype=np.int64)  # planner steps since each env's episode began
        self._steps_view = torch.from_numpy(self.steps)
        self.elapsed_s = np.zeros(n)
        self.command = np.zeros((n, 2))  # (speed m/s, world direction rad)
        self.command_age_s = np.zeros(n)  # since the command began
        self.command_timer = np.zeros(n)
        self.drag_timer = np.zeros(n)
        self.ball_mass = np.zeros(n)
        self.ball_obs = np.zeros((n, 2))  # the observed ball position (world): refreshed, or stale, each step
        self.ball_hist = np.zeros((n, h, 2))  # observed ball positions at the last h planner steps, newest first
        self.robot_hist = np.zeros((n, h + 1, 2))  # the robot's at this and the h planner steps before
        self.step_start_ball = np.zeros((n, 2))  # where the ball was as this planner step began
        self.step_start_s = np.zeros(n)
        self.ball_vel = np.zeros((n, 2))  # the ball's mean velocity over the last planner step
        self.max_ball_dist = np.zeros(n)
        self.episode_ids = np.full(n, -1)
        self._sums = np.zeros((len(task.rewards), n))
        self.recorder: AttemptRecorder | None = None  # set by an evaluation that makes a video
        self.trace: list[tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None  # [] to record (robot, ball, live)
        self.extras: dict = {}
        self._ready = True
        self.reset()

    # ------------------------------------------------------------------ episodes (rsl-rl's VecEnv: PPOPlannerEnv)

    def _draw_episode(self) -> DribbleEpisode:
        t, d = self.task, self.domain
        if self.episodes is not None:
            ep = self.episodes[self.next_episode % len(self.episodes)]
            self.next_episode += 1
            return ep
        yaw = self.rng.uniform(-np.pi, np.pi)
        ball = (self.rng.uniform(t.ball_start_ahead_m.low, t.ball_start_ahead_m.high),
                self.rng.uniform(-t.ball_start_lateral_m, t.ball_start_lateral_m))
        mass = d.ball_mass_kg or t.ball_mass_kg * self.rng.uniform(t.ball_mass_scale.low, t.ball_mass_scale.high)
        drag = d.drag_coefficient if d.drag_coefficient is not None else self._draw_drag()
        return DribbleEpisode(yaw, ball, mass, drag)

    def _draw_drag(self) -> float:
        c = self.task.drag_coefficient
        return float(self.rng.uniform(c.low, c.high))

    def _place(self, ids: np.ndarray, qpos: np.ndarray, rng) -> None:
        """ControllerEnv reset hook (every episode begins here, the controller's own resets after a fall too):
        the robot at the origin, the ball ahead of it, the ball's mass, drag and the first command."""
        if not self._ready:
            return  # the controller env's first reset, inside its constructor: reset() follows
        for j, i in enumerate(ids):
            ep = self._draw_episode()
            if self.episodes is not None:
                self.episode_ids[i] = (self.next_episode - 1) % len(self.episodes)
            yaw = ep.robot_yaw
            qpos[j, 0:2] = 0.0
            qpos[j, 3:7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
            bx, by = ep.ball_offset_m
            b = self.ball_qpos
            qpos[j, b:b + 2] = (np.cos(yaw) * bx - np.sin(yaw) * by, np.sin(yaw) * bx + np.cos(yaw) * by)
            qpos[j, b + 2] = self.domain.ball_radius_m + 0.001
            qpos[j, b + 3:b + 7] = (1.0, 0.0, 0.0, 0.0)
            self.ball_mass[i] = ep.ball_mass_kg
            self.drag.coefficient[i] = ep.drag_coefficient
        self.ctrl.sim.set_body_mass(ids, self.ball_body, self.ball_mass[ids])
        self.drag_timer[ids] = self.task.drag_resample_s
        self.command[ids] = np.nan  # the episode's first command follows
        self._new_commands(ids, np.zeros(len(ids)))

    def _new_commands(self, ids: np.ndarray, at_s: np.ndarray) -> None:
        """The command of envs `ids` at their episode times `at_s`: the schedule's segment (its age restarts when
        it changes), or a new random one."""
        if self.schedule is not None:
            for i, t in zip(ids, at_s):
                seg = np.asarray([s for s in self.schedule if s[0] <= t + 1e-9][-1][1:])
                if not np.array_equal(self.command[i], seg):
                    self.command[i] = seg
                    self.command_age_s[i] = 0.0
            return
        t = self.task
        if self.streams is None:
            k = len(ids)
            self.command[ids, 0] = self.rng.uniform(t.speed_m_s.low, t.speed_m_s.high, size=k)
            self.command[ids, 1] = self.rng.uniform(t.angle_rad.low, t.angle_rad.high, size=k)
        else:
            low, high = (t.speed_m_s.low, t.angle_rad.low), (t.speed_m_s.high, t.angle_rad.high)
            self.command[ids] = self.streams.uniform(ids, low, high, (2,))
        self.command_timer[ids] = t.command_resample_s
        self.command_age_s[ids] = 0.0

    def reset(self) -> np.ndarray:
        self.ctrl.reset_all()
        self._start(np.arange(self.num_envs))
        return self.observe()

    def _start(self, ids: np.ndarray) -> None:
        """Counters and histories of envs whose episode just began (from where the robot and ball are now; an env
        the controller reset after a fall has walked a few controller steps of it already)."""
        robot, ball = self.robot_xy(), self.ball_xy()
        self.steps[ids] = 0
        self.elapsed_s[ids] = 0.0
        self.command_age_s[ids] = 0.0
        self.ball_obs[ids] = self._detect(ball, ids)
        self.ball_hist[ids] = self.ball_obs[ids, None]
        self.robot_hist[ids] = robot[ids, None]
        self.step_start_ball[ids] = ball[ids]
        self.step_start_s[ids] = self.elapsed_s[ids]
        self.ball_vel[ids] = 0.0
        self.max_ball_dist[ids] = np.linalg.norm(ball - robot, axis=1)[ids]
        self._sums[:, ids] = 0.0

    def close(self) -> None:
        self.ctrl.sim.close()

    # ------------------------------------------------------------------ readout

    def robot_xy(self) -> np.ndarray:
        return self.ctrl.sim.qpos[:, :2].copy()

    def ball_xy(self) -> np.ndarray:
        return self.ctrl.sim.qpos[:, self.ball_qpos:self.ball_qpos + 2].copy()

    def robot_ball_dist(self) -> np.ndarray:
        return np.linalg.norm(self.ball_xy() - self.robot_xy(), axis=1)

    def _detect(self, ball: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """The ball's position as the domain's detector reports it to envs ids (None: all; exact in the training
        sim); `ball`: every env's."""
        rows = np.arange(self.num_envs) if ids is None else ids
        if self.domain.position_noise_m == 0:
            return ball[rows]
        # the batch's generator draws for every env, as pretrained:dribble was trained; per-env streams only ids'
        unit = self.rng.normal(size=ball.shape)[rows] if self.streams is None else self.streams.normal(rows, (2,))
        return ball[rows] + unit * self.domain.position_noise_m

    def observe(self) -> np.ndarray:
        """The planner observation, in the order of planner_obs_layout (DribbleTask.observation_blocks)."""
        c = self.ctrl
        rpy = quat_to_rpy(c.sim.qpos[:, 3:7])
        yaw, robot, n = rpy[:, 2], c.sim.qpos[:, :2], self.num_envs
        parts = common_observation(c, rpy, "phase_sin_cos" in self.obs_layout.slices())

        def egocentric(points: np.ndarray) -> np.ndarray:  # (N, k, 2) world -> (N, 2k) from the robot, heading frame
            rel = points - robot[:, None]
            cs, sn = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
            return np.stack([cs * rel[..., 0] + sn * rel[..., 1], -sn * rel[..., 0] + cs * rel[..., 1]],
                            axis=-1).reshape(n, -1)

        speed, angle = self.command[:, 0], self.command[:, 1]
        parts += [egocentric(self.ball_hist), egocentric(self.robot_hist[:, 1:]),
                  np.stack([np.sin(yaw), np.cos(yaw)], axis=1),
                  np.stack([speed, np.sin(angle), np.cos(angle)], axis=1)]
        if self.task.robot_frame_obs:
            parts.append(np.stack([speed * np.cos(angle - yaw), speed * np.sin(angle - yaw)], axis=1))
        return np.concatenate(parts, axis=1).astype(np.float32)

    def critic_observation(self) -> np.ndarray:
        """The critic's privileged blocks, in the order of planner_critic_layout (DribbleTask.critic_blocks)."""
        c = self.ctrl
        yaw = quat_to_rpy(c.sim.qpos[:, 3:7])[:, 2]
        return np.concatenate([self.drag.coefficient[:, None], self.ball_mass[:, None],
                               rotate_yaw(self.ball_vel, yaw), rotate_yaw(c.sim.qvel[:, :2], yaw),
                               rotate_yaw(self.ball_xy() - self.robot_xy(), yaw)], axis=1).astype(np.float32)

    # ------------------------------------------------------------------ step

    def _perturb(self) -> None:
        """DribbleBot's training perturbations, drawn per controller step: kicks and re-placements of the ball."""
        t, n, sim = self.task, self.num_envs, self.ctrl.sim
        kick = np.nonzero(self.rng.random(n) < t.kick_prob)[0]
        if len(kick):
            sim.add_qvel_columns(kick, self.ball_dof, self.rng.uniform(-t.kick_max_m_s, t.kick_max_m_s,
                                                                         size=(len(kick), 2)))
        moved = np.nonzero(self.rng.random(n) < t.replace_prob)[0]
        if len(moved):
            robot, old = self.robot_xy()[moved], self.ball_xy()[moved]
            new = robot + self.rng.uniform(-t.replace_within_m, t.replace_within_m, size=(len(moved), 2))
            near = np.linalg.norm(new - robot, axis=1) < t.ball_clearance_m
            while near.any():  # never inside or under the robot
                new[near] = robot[near] + self.rng.uniform(-t.replace_within_m, t.replace_within_m,
                                                           size=(int(near.sum()), 2))
                near = np.linalg.norm(new - robot, axis=1) < t.ball_clearance_m
            sim.set_qpos_columns(moved, self.ball_qpos, new)
            sim.add_qvel_columns(moved, self.ball_dof, -sim.qvel[moved, self.ball_dof:self.ball_dof + 6])
            self.step_start_ball[moved] += new - old  # the jump is not the ball's velocity

    def _after_ctrl_step(self, live: np.ndarray) -> None:
        if self.training:
            self._perturb()
        ball, robot = self.ball_xy(), self.robot_xy()
        detected = self._detect(ball)
        if self.training and self.task.observation_refresh_prob < 1:
            fresh = self.rng.random(self.num_envs) < self.task.observation_refresh_prob
            self.ball_obs[fresh] = detected[fresh]
        else:
            self.ball_obs[:] = detected
        self.elapsed_s += self.dt_ctrl
        self.command_age_s += self.dt_ctrl
        dist = np.linalg.norm(ball - robot, axis=1)
        self.max_ball_dist = np.where(live, np.maximum(self.max_ball_dist, dist), self.max_ball_dist)
        if self.recorder is not None:
            self.recorder.record(self.ctrl.sim.qpos, live, self.command)
        if self.trace is not None:
            self.trace.append((robot, ball, live.copy()))

    def advance(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """One planner step (the controller over one swing phase): (reward, terminated, truncated, info). Ended
        envs start their next episode; info holds the step's measures from before that."""
        pairs, cmd = self.action_to_goal(action)
        command = self.command.copy()  # the command this step was taken under
        fell = run_swing_phase(self.ctrl, self.policy, pairs, cmd, self.max_ctrl_steps, self._after_ctrl_step)
        self.steps += 1
        robot, ball = self.robot_xy(), self.ball_xy()
        duration = np.maximum(self.elapsed_s - self.step_start_s, self.dt_ctrl)
        self.ball_vel = (ball - self.step_start_ball) / duration[:, None]
        dist = np.linalg.norm(ball - robot, axis=1)
        yaw = quat_to_rpy(self.ctrl.sim.qpos[:, 3:7])[:, 2]
        robot_vel = (robot - self.robot_hist[:, 0]) / duration[:, None]  # robot_hist[:, 0]: where this step began
        state = terms.DribbleState(ball_vel_xy=self.ball_vel, command_speed=command[:, 0],
                                   command_angle=command[:, 1], robot_ball_dist=dist, robot_to_ball_xy=ball - robot,
                                   robot_yaw=yaw, robot_vel_xy=robot_vel, residual=pairs)
        reward = np.zeros(self.num_envs)
        parts = {}
        for k, (name, term) in enumerate(self.task.rewards.items()):
            parts[name] = term.weight * terms.REWARD_TERMS[name](state, **term.params)
            parts[name][fell] = 0.0  # the controller reset these envs mid-step: the ball jumped
            reward += parts[name]
            self._sums[k] += parts[name]
        lost = self.training & (dist > self.task.lose_ball_m)
        terminated = fell | lost
        truncated = ~terminated & (self.steps >= self.max_episode_length)
        done = terminated | truncated
        # the histories gain this step's positions (newest first)
        self.ball_hist = np.concatenate([self.ball_obs[:, None], self.ball_hist[:, :-1]], axis=1)
        self.robot_hist = np.concatenate([robot[:, None], self.robot_hist[:, :-1]], axis=1)
        info = {"fell": fell, "lost": lost, "ball_vel": self.ball_vel.copy(), "command": command, "step_s": duration,
                "command_age_s": self.command_age_s.copy(), "elapsed_s": self.elapsed_s.copy(),
                "robot_xy": robot, "ball_xy": ball, "robot_yaw": yaw, "robot_vel": robot_vel, "robot_ball_dist": dist,
                "max_ball_dist": self.max_ball_dist.copy(), "reward_terms": parts,
                "episode_ids": self.episode_ids.copy(), "log": self._episode_log(done, fell, lost, dist)}
        self._update_commands_and_drag(~done)
        self.step_start_ball[:] = ball
        self.step_start_s[:] = self.elapsed_s
        if done.any():
            ids = np.nonzero(done)[0]
            self.ctrl.reset_envs(ids[~fell[ids]])  # fallen envs were already reset by the controller
            self._start(ids)
        return reward, terminated, truncated, info

    def _update_commands_and_drag(self, going_on: np.ndarray) -> None:
        """Envs that go on: the schedule's command at their time, or a new random one when due; a new drag when
        due (training)."""
        ids = np.nonzero(going_on)[0]
        if self.schedule is not None:
            self._new_commands(ids, self.elapsed_s[ids])
        else:
            self.command_timer[ids] -= self.elapsed_s[ids] - self.step_start_s[ids]
            due = ids[self.command_timer[ids] <= 0]
            if len(due):
                self._new_commands(due, self.elapsed_s[due])
        if self.training and self.domain.drag_coefficient is None:
            self.drag_timer[ids] -= self.elapsed_s[ids] - self.step_start_s[ids]
            for i in ids[self.drag_timer[ids] <= 0]:
                self.drag.coefficient[i] = self._draw_drag()
                self.drag_timer[i] = self.task.drag_resample_s

    def _episode_log(self, done: np.ndarray, fell: np.ndarray, lost: np.ndarray, dist: np.ndarray) -> dict:
        """Per-term reward rates (per second) and how the episodes ending now ended (rsl-rl's extras["log"])."""
        ids = np.nonzero(done)[0]
        if not len(ids):
            return {}
        log = self.reward_rates(ids)
        log["Episode_Dribble/fell"] = torch.tensor(float(fell[ids].mean()))
        log["Episode_Dribble/ball_lost"] = torch.tensor(float(lost[ids].mean()))
        log["Episode_Dribble/final_robot_ball_dist"] = torch.tensor(float(dist[ids].mean()))
        return log

    # ------------------------------------------------------------------ checkpoints

    STATE_ARRAYS = ("elapsed_s", "command", "command_age_s", "command_timer", "drag_timer", "ball_mass", "ball_obs",
                    "ball_hist", "robot_hist", "step_start_ball", "step_start_s", "ball_vel", "max_ball_dist",
                    "episode_ids", "_sums")
    IN_PLACE = ("steps",)  # the torch view rsl-rl reads shares it

    def state_dict(self) -> dict:
        """Everything that decides this env's future besides its controller env's (ControllerEnv.state_dict,
        included): counters, commands and their timers, drag coefficients, ball masses, the observed ball and
        the histories, the episode's measures, the next fixed episode, the rng, as tensors."""
        arrays = {k: array_state(getattr(self, k)) for k in self.STATE_ARRAYS + self.IN_PLACE}
        arrays["drag_coefficient"] = array_state(self.drag.coefficient)
        return {"num_envs": self.num_envs, "arrays": arrays, "next_episode": self.next_episode,
                "rng": rng_state(self.rng), "controller": self.ctrl.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict() of an env of this config (ValueError, nothing changed, if it does not fit)."""
        if int(state["num_envs"]) != self.num_envs:
            raise ValueError(f"a Dribble env state of {int(state['num_envs'])} envs does not fit this env of "
                             f"{self.num_envs} envs")
        names = self.STATE_ARRAYS + self.IN_PLACE + ("drag_coefficient",)
        arrays = {k: state_array(state["arrays"][k]) for k in names}
        for k in names:
            mine = self.drag.coefficient if k == "drag_coefficient" else getattr(self, k)
            if arrays[k].shape != mine.shape:
                raise ValueError(f"Dribble env state {k!r}: shape {arrays[k].shape}, this env has {mine.shape}")
        self.ctrl.load_state_dict(state["controller"])
        for k in self.STATE_ARRAYS:
            setattr(self, k, arrays[k])
        self.steps[...] = arrays["steps"]
        self.drag.coefficient[...] = arrays["drag_coefficient"]
        self.next_episode = int(state["next_episode"])
        set_rng_state(self.rng, state["rng"])


def make_dribble_env(spec: JobSpec, controller: tuple[ControllerPolicy, JobSpec], domain: DribbleDomain,
                     task: DribbleTask, observation: ObservationSpec, num_envs: int,
                     randomization: RandomizationSpec | None = None, sim_threads: int | None = None,
                     seed: int | None = None, **options) -> DribbleEnv:
    """The one Dribble env factory: the planner job `spec`'s robot and gait over a frozen controller (its policy and
    job spec), in `domain` (randomization: the training sim's dynamics randomization; None = the domain's fixed
    physics). `options`: training (DribbleBot's perturbations), episode_length_s, fixed episodes, a command
    schedule (the evaluation protocols')."""
    if sim_threads is not None:
        domain = dataclasses.replace(domain, sim=domain.sim.model_copy(update={"threads": sim_threads}))
    policy, controller_spec = controller
    return DribbleEnv(robot=spec.robot, gait=spec.gait, residual=spec.residual, task=task, observation=observation,
                      controller=controller_spec, controller_policy=policy, domain=domain,
                      randomization=randomization, seed=spec.seed if seed is None else seed, num_envs=num_envs,
                      **options)
