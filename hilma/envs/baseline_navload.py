"""The end-to-end NavLoad baselines' env (paper Sec. VI-A1, Table I): one policy sets the Go1's 12 joint targets at
50 Hz and pushes the load to the goal, with no controller or planner in between. An rsl-rl VecEnv.

It is the controller's training env (ControllerEnv: the same physics, PD, dynamics randomization, observation
noise, proprioceptive history and terminations) with NavLoad's load and goal in the scene, placed by NavLoad's own
episode sampler, NavLoad's observation blocks in front of the proprioception, and each baseline's reward
(hilma.envs.baseline_terms) plus NavLoad's task reward. Actions are joint-target offsets from the default pose
(action_scale_rad; the controller's `action_feedforward: none`). `BaselineProtocolEnv` gives it the interface of
hilma.eval.navload.run_protocol (Table I's attempts).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch
from tensordict import TensorDict

from hilma.compile import spaces
from hilma.envs import baseline_terms as bterms
from hilma.envs.controller import ControllerEnv, ControllerEnvConfig, columns
from hilma.envs.frames import rotate_yaw, wrap_angle
from hilma.envs.load_noise import LoadTagNoise
from hilma.envs.navload import (LOAD, REST_S, REST_SPEED_M_S, AttemptMeasures, Episode, NavLoadDomain, NavLoadEnv,
                                place_episode)
from hilma.envs.recording import AttemptRecorder
from hilma.gait.bezier import pair_params_to_legs
from hilma.gait.kinematics import foot_positions_base
from hilma.sim.scene import LEG_CONTACT_SUFFIX
from hilma.spec.algorithm import AMPSpec, MotionTrackingSpec
from hilma.spec.experiment import PLANNER_RANDOMIZATION, TRAIN_DOMAIN
from hilma.spec.job import JobSpec
from hilma.spec.randomization import RandomizationSpec
from hilma.spec.tasks.locomotion import LocomotionTask
from hilma.spec.tasks.navload import NavLoadTask
from hilma.storage import array_state, rng_state, set_rng_state, state_array


class _Episodes:
    """NavLoad's episode starts: NavLoadEnv's own sampler (imported, not copied, so baselines and planners train on
    the same starts): the fixed protocol starts in order, else the task's random ones, from NavLoadEnv's stream."""

    sample = NavLoadEnv._sample_episode  # reads task, episodes, next_episode, rng

    def __init__(self, task: NavLoadTask, seed: int, episodes: list[Episode] | None):
        self.task, self.episodes, self.next_episode = task, episodes, 0
        self.rng = np.random.default_rng(seed + 7919)


def quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N,3) world vectors v in the frames of wxyz quaternions q (N,4): R(q)^T v."""
    w, u = q[:, 0:1], q[:, 1:4]
    return v * (2.0 * w * w - 1.0) - 2.0 * w * np.cross(u, v) + 2.0 * u * np.sum(u * v, axis=1, keepdims=True)


class BaselineNavLoadEnv(ControllerEnv):
    """N Go1s, each with a load and a goal; one policy step = one controller step (sim.policy_dt_s)."""

    def __init__(self, *, spec: JobSpec, domain: NavLoadDomain, num_envs: int, randomization: RandomizationSpec,
                 episodes: list[Episode] | None = None, episode_length_s: float | None = None,
                 end_at_rest: bool | None = None):
        """end_at_rest: episodes end (terminated) once the load, having entered the success disc, has been at rest,
        as NavLoadEnv's; None = the task's (NavLoadTask.end_at_rest). BaselineProtocolEnv ends its attempts itself."""
        stage = spec.stage
        self.task: NavLoadTask = stage.task
        self.end_at_rest = self.task.end_at_rest if end_at_rest is None else end_at_rest
        self.alg = stage.algorithm
        self.domain = domain
        self.reference = isinstance(self.alg, MotionTrackingSpec)  # observes (and tracks) the CPG reference
        self.amp = isinstance(self.alg, AMPSpec)
        self._ready = False  # ControllerEnv's constructor resets once before the load exists
        self._episodes = _Episodes(self.task, spec.seed, episodes)
        loco_task = LocomotionTask(episode_length_s=episode_length_s or self.task.episode_length_s,
                                   action_feedforward="none")
        if not domain.trunk_contact_is_fall:
            loco_task = loco_task.model_copy(update={"terminations": {
                k: v for k, v in loco_task.terminations.items() if k != "base_contact"}})
        self.goal = np.zeros((num_envs, 2))
        self.episode_ids = np.full(num_envs, -1)
        super().__init__(ControllerEnvConfig(
            robot=spec.robot, sim=domain.sim, gait=spec.gait, residual=spec.residual, task=loco_task,
            observation=stage.observation, randomization=randomization, num_envs=num_envs, seed=spec.seed,
            objects=(domain.load_object(),), explicit_pd=domain.explicit_pd,
            zero_torque_speed_rad_s=domain.zero_torque_speed_rad_s, stall_torque_scale=domain.stall_torque_scale,
            latency_s=domain.latency_s, resample_goals=False, place_objects=self._place, leg_floor_contacts=True,
            per_env_streams=episodes is not None))
        n = self.num_envs
        self.load_noise = LoadTagNoise(domain.noise_far_std_m, domain.noise_near_std_m, domain.noise_near_radius_m,
                                       n, self.rng, spec.seed, per_attempt=episodes is not None)
        jid = self.model.joint(f"{LOAD}_root").id
        self.load_qpos = int(self.model.jnt_qposadr[jid])
        self.load_dof = int(self.model.jnt_dofadr[jid])
        self.obs_layout = spaces.baseline_obs_layout(self.task, spec.robot, stage.observation, self.reference)
        self.obs_dim = self.obs_layout.size
        self.amp_layout = spaces.amp_state_layout(spec.robot)
        leg = [s for s in self.sim.sensor_names if s.endswith(LEG_CONTACT_SUFFIX)]
        self._leg_cols = columns(self.sim.sensor_columns(leg)) if leg else None
        planner_step = spec.gait.swing_period_s
        terms = bterms.REWARD_TERMS
        # Terms of weight 0 are off (legged_gym leaves them uncomputed too).
        self._terms = [(k, terms[k], t.weight, t.params) for k, t in self.alg.rewards.items() if t.weight != 0]
        self._task_terms = [(k, bterms.TASK_TERMS[k], t.weight * bterms.task_weight_scale(k, self.dt, planner_step),
                             t.params) for k, t in self.task.rewards.items() if t.weight != 0]
        names = [k for k, *_ in self._terms] + [k for k, *_ in self._task_terms]
        self._sums = np.zeros((len(names), n))
        self.episode_sums = dict(zip(names, self._sums))
        self.prev_dist = np.zeros(n)
        self.prev_robot_load_dist = np.zeros(n)
        self.attempt = AttemptMeasures(n, self.task.success_radius_m, REST_SPEED_M_S, self.dt)  # end_at_rest only
        self._all_envs = np.ones(n, dtype=bool)  # attempts in training: every env is in one
        self.last_dq = np.zeros((n, self.nj))
        self.air_time = np.zeros((n, 4))
        self.last_contacts = np.zeros((n, 4), dtype=bool)
        self.joint_range = np.stack([self.joint_low, self.joint_high], axis=1)
        self._amp_prev: np.ndarray | None = None
        self._ready = True
        self.reset_all()

    # ------------------------------------------------------------------ episodes and commands

    def _place(self, ids: np.ndarray, qpos: np.ndarray, rng) -> None:
        """ControllerEnv reset hook: robot, load and goal where the episode starts (as NavLoadEnv places them)."""
        if not self._ready:
            return
        for j, i in enumerate(ids):
            ep = self._episodes.sample()
            if self._episodes.episodes is not None:
                self.episode_ids[i] = (self._episodes.next_episode - 1) % len(self._episodes.episodes)
            place_episode(qpos[j], ep, self.load_qpos, self.domain.load_size_m[2])
            self.goal[i] = ep.goal_xy
        self.load_noise.start(ids, self.episode_ids[ids])

    def heuristic_command(self) -> np.ndarray:
        """(N,3) the command the tracking terms (and Motion Tracking's reference) follow, at the current state."""
        if self.reference and self.alg.command_source == "fixed_trot":
            return np.tile(np.asarray(self.alg.fixed_command, dtype=np.float64), (self.num_envs, 1))
        return bterms.toward_load_command(self.base_xy, self.rpy[:, 2], self.load_xy(), self.goal,
                                          **self.alg.command.model_dump(), low=self.cmd_low, high=self.cmd_high)

    def _sample_goals(self, ids: np.ndarray) -> None:
        """No Bezier residual, and the heuristic command: the nominal CPG reference (ControllerEnv's own goals)."""
        self.bezier_pairs[ids] = 0.0
        self.command[ids] = self.heuristic_command()[ids] if self._ready else 0.0
        self.foot_refs.update(ids, self.command[ids], pair_params_to_legs(self.bezier_pairs[ids]))
        self.resample_timer[ids] = np.inf
        self.desired_yaw[ids] = self.rpy[ids, 2]

    def _reset(self, ids: np.ndarray) -> None:
        super()._reset(ids)
        if self._ready and len(ids):
            self.prev_dist[ids] = self.load_goal_dist()[ids]
            self.prev_robot_load_dist[ids] = self.robot_load_dist()[ids]
            self.attempt.start(ids, self.load_xy(), self.prev_dist)
            self.last_dq[ids] = self.dq[ids]
            self.air_time[ids] = 0.0
            self.last_contacts[ids] = False

    # ------------------------------------------------------------------ readout

    def load_xy(self) -> np.ndarray:
        return self.sim.qpos[:, self.load_qpos:self.load_qpos + 2].copy()

    def robot_xy(self) -> np.ndarray:
        return self.sim.qpos[:, :2].copy()

    def load_speed(self) -> np.ndarray:
        return np.linalg.norm(self.sim.qvel[:, self.load_dof:self.load_dof + 3], axis=1)

    def load_goal_dist(self) -> np.ndarray:
        return np.linalg.norm(self.load_xy() - self.goal, axis=1)

    def robot_load_dist(self) -> np.ndarray:
        return np.linalg.norm(self.load_xy() - self.base_xy, axis=1)

    def _observed_load(self) -> np.ndarray:
        """The domain's UWB-like load position (noisier near the robot), as NavLoadEnv observes it."""
        return self.load_noise.observe(self.load_xy(), self.base_xy)

    def task_observation(self) -> np.ndarray:
        """The task's planner observation blocks (NavLoadTask.observation_blocks(), in that order)."""
        yaw, robot = self.rpy[:, 2], self.base_xy
        load = self._observed_load()
        parts = [robot, np.sin(yaw)[:, None], np.cos(yaw)[:, None], load, self.goal]
        if self.task.robot_frame_obs:
            parts += [rotate_yaw(load - robot, yaw), rotate_yaw(self.goal - load, yaw)]
        return np.concatenate(parts, axis=1)

    def amp_state(self) -> np.ndarray:
        """(N,43) AMP's discriminator state (spaces.amp_state_layout), from the true state (no noise)."""
        qpos, qvel = self.sim.qpos, self.sim.qvel
        v_base = quat_rotate_inverse(qpos[:, 3:7], qvel[:, 0:3])
        feet = foot_positions_base(self.q).reshape(self.num_envs, -1)
        return np.concatenate([self.q, feet, v_base, qvel[:, 3:6], self.dq, self.base_z[:, None]], axis=1)

    def _observations(self) -> TensorDict:
        n, sl = self.num_envs, self._actor_slices
        parts = [self.task_observation(), self._actor_obs[:, sl["proprio_history"]]]
        if self.hist:
            parts.append(self._actor_obs[:, sl["action_history"]])
        if self.reference:
            if self.cfg.observation.phase:
                parts += [np.sin(self.phi)[:, None], np.cos(self.phi)[:, None]]
            parts.append(self.command)
        groups = {"policy": torch.from_numpy(np.concatenate(parts, axis=1).astype(np.float32))}
        if self.cfg.observation.privileged_critic:
            load_vel = self.sim.qvel[:, self.load_dof:self.load_dof + 2]
            priv = [self.lin_vel_yaw, self.base_z[:, None], self.foot_fp.reshape(n, -1),
                    self.target_fp.reshape(n, -1), self.contact, self.friction[:, None], load_vel]
            groups["privileged"] = torch.from_numpy(np.concatenate(priv, axis=1).astype(np.float32))
        return TensorDict(groups, batch_size=[n])

    # ------------------------------------------------------------------ step

    def _state(self, a: np.ndarray, dist: np.ndarray, load: np.ndarray) -> bterms.BaselineState:
        # legged_gym's foot contact filter (a touch now or at the last step) and air time at touchdown
        contact_filt = self.contact | self.last_contacts
        self.last_contacts = self.contact.copy()
        first = (self.air_time > 0) & contact_filt
        self.air_time += self.dt
        air_at_touchdown = np.where(first, self.air_time, 0.0)
        self.air_time *= ~contact_filt
        legs = (self.sim.sensordata[:, self._leg_cols] > 0) if self._leg_cols is not None else \
            np.zeros((self.num_envs, 0), dtype=bool)
        torque = np.minimum(np.maximum(self.kp * (self.targets - self.q) - self.kd * self.dq,
                                       self._neg_torque_limit), self.torque_limit)
        return bterms.BaselineState(
            foot_pos_fp=self.foot_fp, foot_target_fp=self.target_fp, is_swing=self.is_swing, rpy=self.rpy,
            ang_vel_body=self.ang_vel, lin_vel_yaw=self.lin_vel_yaw, base_height=self.base_z,
            command=self.command, yaw_error=wrap_angle(self.desired_yaw - self.rpy[:, 2]), action=a,
            last_action=self.last_action, torque=torque, trunk_contact=self.trunk_contact,
            load_goal_dist=dist, prev_load_goal_dist=self.prev_dist,
            robot_load_dist=np.linalg.norm(load - self.base_xy, axis=1),
            prev_robot_load_dist=self.prev_robot_load_dist,
            joint_pos=self.q, joint_vel=self.dq, joint_acc=(self.dq - self.last_dq) / self.dt,
            default_joint_pos=self.default_q, joint_range=self.joint_range,
            projected_gravity=bterms.projected_gravity(self.rpy), feet_first_contact=first,
            feet_air_time=air_at_touchdown, leg_collisions=legs)

    def step(self, actions):
        clip = self.cfg.task.action_clip
        a = np.clip(torch.as_tensor(actions).detach().cpu().numpy().astype(np.float64), -clip, clip)
        self.last_action, self.action = self.action, a
        self.targets = self._joint_targets(a)
        bad = self.sim.step(self.targets, self.cfg.sim.substeps)
        self.t += self.dt
        self.clock += self.dt
        self._episode_length += 1
        self._read()
        self.load_noise.advance()
        self._update_targets_fp()
        self.desired_yaw = wrap_angle(self.desired_yaw + self.command[:, 2] * self.dt)
        load = self.load_xy()
        dist = np.linalg.norm(load - self.goal, axis=1)
        state = self._state(a, dist, load)
        terminated, term_counts = self._terminations(state)
        if self.end_at_rest:  # before the task terms: rest_at_goal pays at this end
            self.attempt.track(self._all_envs, load, self.goal, self.load_speed(), self._episode_length * self.dt)
            state.ended_at_rest = ~terminated & self.attempt.entered & self.attempt.at_rest(REST_S)
            term_counts["at_rest_in_disc"] = float(state.ended_at_rest.sum())
            terminated = terminated | state.ended_at_rest

        n = self.num_envs
        rows = self._sums  # (terms, N): this step's weighted terms are added below
        step_rows = np.zeros_like(rows)
        k = 0
        for _, fn, w, params in self._terms:
            step_rows[k] = w * fn(state, **params)
            k += 1
        loco = step_rows[:k].sum(axis=0) if k else np.zeros(n)
        if getattr(self.alg, "only_positive_rewards", False):
            loco = np.maximum(loco, 0.0)  # legged_gym's clip, before the task terms (move_load is often < 0)
        for _, fn, w, params in self._task_terms:
            step_rows[k] = w * fn(state, **params)
            k += 1
        reward = loco + step_rows[len(self._terms):].sum(axis=0)
        bad = self._guard_nonfinite(reward, bad)
        step_rows[:, bad] = 0.0
        rows += step_rows
        done, time_out = self._end_step(terminated, bad, a)
        amp_next = self.amp_state() if self.amp else None
        self.prev_dist = dist
        self.prev_robot_load_dist = state.robot_load_dist
        self.last_dq = self.dq.copy()

        ids = np.nonzero(done)[0]
        episode = {}
        if len(ids):
            episode = self._episode_log(ids, time_out, term_counts)
            episode["Episode_NavLoad/final_load_goal_dist"] = torch.tensor(float(dist[ids].mean()))
            episode["Episode_NavLoad/success"] = torch.tensor(float((dist[ids] <= self.task.success_radius_m).mean()))
            self._reset(ids)
        episode["Sim/nan_resets_total"] = torch.tensor(float(self.nan_resets))
        # The next step's command, at the state the policy observes now (ids: their new episode's).
        self.set_goals(self.bezier_pairs, self.heuristic_command())
        self._resample_and_push()
        self.extras = {"time_outs": torch.from_numpy(time_out & ~terminated & ~bad), "log": episode}
        if self.amp:
            prev = self._amp_prev if self._amp_prev is not None else amp_next
            self._amp_prev = self.amp_state() if len(ids) else amp_next
            # The discriminator's policy transition (s_t, s_t+1): s_t+1 before any reset of this step.
            self.extras["amp"] = (torch.from_numpy(prev.astype(np.float32)),
                                  torch.from_numpy(amp_next.astype(np.float32)))
        return (self._observations(), torch.from_numpy(reward.astype(np.float32)),
                torch.from_numpy(done.astype(np.int64)), self.extras)

    # ------------------------------------------------------------------ checkpoints

    # The baseline's own arrays that decide its future, beside ControllerEnv's. `_sums` is restored in place
    # (episode_sums holds views of its rows).
    NAVLOAD_ARRAYS = ("goal", "episode_ids", "prev_dist", "prev_robot_load_dist", "last_dq", "air_time",
                      "last_contacts")

    def state_dict(self) -> dict:
        """ControllerEnv.state_dict() and the baseline's own state: goals, distances, legged_gym's contact and
        air-time memory, the reward sums, the last AMP state, the attempts' measures and the episode starts'
        stream."""
        state = super().state_dict()
        state["navload"] = {
            "arrays": {k: array_state(getattr(self, k)) for k in self.NAVLOAD_ARRAYS + ("_sums",)},
            "attempt": {k: array_state(getattr(self.attempt, k)) for k in AttemptMeasures.STATE},
            "amp_prev": None if self._amp_prev is None else array_state(self._amp_prev),
            "episodes": {"next_episode": self._episodes.next_episode, "rng": rng_state(self._episodes.rng)}}
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict() of an env of this config (ValueError, nothing changed, if it does not fit). A
        checkpoint from before the baseline's own state was kept restores ControllerEnv's only: the episodes under
        way then keep this env's fresh goals."""
        own = state.get("navload")
        if own is not None:
            arrays = {k: state_array(v) for k, v in own["arrays"].items()}
            attempt = {k: state_array(v) for k, v in own["attempt"].items()}
            for owner, names, items in ((self, self.NAVLOAD_ARRAYS + ("_sums",), arrays),
                                        (self.attempt, AttemptMeasures.STATE, attempt)):
                for k in names:
                    if k not in items or items[k].shape != getattr(owner, k).shape:
                        raise ValueError(f"baseline env state {k!r} does not fit this env's "
                                         f"{getattr(owner, k).shape}")
        super().load_state_dict(state)
        if own is None:
            return
        for k in self.NAVLOAD_ARRAYS:
            setattr(self, k, arrays[k])
        self._sums[...] = arrays["_sums"]
        for k, v in attempt.items():
            setattr(self.attempt, k, v)
        self._amp_prev = None if own["amp_prev"] is None else state_array(own["amp_prev"])
        self._episodes.next_episode = int(own["episodes"]["next_episode"])
        set_rng_state(self._episodes.rng, own["episodes"]["rng"])

    def reset_all(self) -> None:
        super().reset_all()
        if self._ready:
            self._amp_prev = self.amp_state() if self.amp else None

    def close(self) -> None:
        self.sim.close()


class BaselineProtocolEnv:
    """hilma.eval.navload.run_protocol's interface over a BaselineNavLoadEnv (as NavLoadEnv.step / _track give
    it): numpy observations and actions, one policy step per step; an attempt ends on a fall, at the timeout, or
    (end_at_rest) once the load, having entered the success disc, has been at rest for rest_s."""

    def __init__(self, env: BaselineNavLoadEnv, *, episode_length_s: float, success_radius_m: float,
                 end_at_rest: bool, rest_speed_m_s: float, rest_s: float):
        self.ctrl = env  # run_protocol reads env.ctrl.sim and env.ctrl.model (videos)
        self.num_envs = n = env.num_envs
        self.obs_dim, self.act_dim = env.obs_dim, env.num_actions
        self.dt_ctrl = env.dt
        self.max_steps = int(math.ceil(episode_length_s / env.dt))
        self.max_planner_steps = self.max_steps  # the protocol's step budget (one policy step per step here)
        self.success_radius, self.end_at_rest = success_radius_m, end_at_rest
        self.rest_speed, self.rest_s = rest_speed_m_s, rest_s
        self.steps = np.zeros(n, dtype=np.int64)
        self.elapsed_s = np.zeros(n)
        self.attempt = AttemptMeasures(n, success_radius_m, rest_speed_m_s, self.dt_ctrl)
        self.recorder: AttemptRecorder | None = None  # set by an evaluation that makes a video

    def load_xy(self) -> np.ndarray:
        return self.ctrl.load_xy()

    def robot_xy(self) -> np.ndarray:
        return self.ctrl.robot_xy()

    def observe(self) -> np.ndarray:
        return self.ctrl.get_observations()["policy"].numpy()

    def reset(self) -> np.ndarray:
        self.ctrl.reset_all()
        self._start(np.arange(self.num_envs))
        return self.observe()

    def _start(self, ids: np.ndarray) -> None:
        self.steps[ids] = 0
        self.elapsed_s[ids] = 0.0
        self.attempt.start(ids, self.load_xy(), self.ctrl.load_goal_dist())

    def step(self, action: np.ndarray):
        obs, reward, done, extras = self.ctrl.step(torch.as_tensor(np.asarray(action), dtype=torch.float32))
        done = done.numpy().astype(bool)
        fell = done & ~extras["time_outs"].numpy().astype(bool)
        if self.recorder is not None:
            self.recorder.record(self.ctrl.sim.qpos, ~fell)
        self.elapsed_s += self.dt_ctrl
        self.steps += 1
        self.attempt.track(~fell, self.load_xy(), self.ctrl.goal, self.ctrl.load_speed(), self.elapsed_s)
        dist = self.ctrl.load_goal_dist()
        terminated = fell | (self.end_at_rest & self.attempt.entered & self.attempt.at_rest(self.rest_s))
        truncated = ~terminated & (self.steps >= self.max_steps)
        info = {"success": dist <= self.success_radius, "fell": fell, "elapsed_s": self.elapsed_s.copy(),
                "load_goal_dist": dist, **self.attempt.info(self.rest_s), "reward": reward.numpy()}
        ended = terminated | truncated
        if ended.any():
            ids = np.nonzero(ended)[0]
            info["episode_ids"] = self.ctrl.episode_ids[ids].copy()
            self.ctrl.reset_envs(ids[~fell[ids]])  # fallen envs were already reset by the env
            self._start(ids)
            obs = self.ctrl.get_observations()
        return obs["policy"].numpy(), reward.numpy(), terminated, truncated, info

    def close(self) -> None:
        self.ctrl.close()


def make_baseline_env(spec: JobSpec, domain: NavLoadDomain | None = None, num_envs: int | None = None,
                      randomization: RandomizationSpec | None = None, episodes: list[Episode] | None = None,
                      episode_length_s: float | None = None, sim_threads: int | None = None,
                      end_at_rest: bool | None = None) -> BaselineNavLoadEnv:
    """The one baseline env factory, from the train_baseline job's typed `spec`: its training sim ('train' domain,
    the stage's dynamics randomization and budget's envs) unless a domain (a suite's physics; fixed unless
    `randomization`) is given."""
    stage = spec.stage
    if domain is None:
        domain = NavLoadDomain.training(spec.sim, stage.task)
        randomization = stage.randomization if randomization is None else randomization
    if sim_threads is not None:
        domain = dataclasses.replace(domain, sim=domain.sim.model_copy(update={"threads": sim_threads}))
    return BaselineNavLoadEnv(spec=spec, domain=domain, num_envs=num_envs or stage.budget.num_envs,
                              randomization=randomization or PLANNER_RANDOMIZATION, episodes=episodes,
                              episode_length_s=episode_length_s, end_at_rest=end_at_rest)


def make_baseline_protocol_env(spec: JobSpec, domain: NavLoadDomain, *, episodes: list[Episode], num_envs: int,
                               end_at_rest: bool, episode_length_s: float, success_radius_m: float,
                               rest_speed_m_s: float, rest_s: float) -> BaselineProtocolEnv:
    """What run_protocol's make_env(...) returns for a baseline: fixed physics, fixed starts, attempts."""
    # The inner episode outlasts the attempt: the adapter ends it (timeout, rest), the env only on a fall.
    env = make_baseline_env(spec, domain, num_envs, episodes=episodes, episode_length_s=episode_length_s + 1.0,
                            end_at_rest=False)
    return BaselineProtocolEnv(env, episode_length_s=episode_length_s, success_radius_m=success_radius_m,
                               end_at_rest=end_at_rest, rest_speed_m_s=rest_speed_m_s, rest_s=rest_s)


def training_domain(spec: JobSpec) -> NavLoadDomain:
    return NavLoadDomain.named(TRAIN_DOMAIN, spec, spec.stage.task)
