"""The controller environment (paper Sec. IV-B): N Go1s in MuJoCo tracking CPG + Bezier feet; an rsl-rl VecEnv."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from hilma.compile import spaces
from hilma.envs import locomotion_terms as terms
from hilma.envs.frames import YawFrame, quat_to_rpy, world_to_footprint, wrap_angle
from hilma.envs.streams import PerEnvStreams
from hilma.errors import NotImplementedInHilma
from hilma.gait.bezier import FootReferences, pair_params_to_legs
from hilma.gait.cpg import gait_phase
from hilma.gait.go1 import NEUTRAL_FOOT_XY
from hilma.gait.kinematics import footprint_to_base, joint_targets_from_feet
from hilma.sim.batch import BatchedSim
from hilma.sim.explicit_pd import ExplicitPDSim
from hilma.sim.robot import home_qpos, robot_index, stance_targets
from hilma.sim.scene import SceneObject, build_scene
from hilma.spec.gait import GaitSpec
from hilma.spec.job import JobSpec
from hilma.spec.observation import ObservationSpec
from hilma.spec.randomization import RandomizationSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.tasks.locomotion import LocomotionTask
from hilma.storage import array_state, rng_state, set_rng_state, state_array

TOUCH_THRESHOLD_N = 1.0
PER_ENV_STREAM = 7922  # per_env_streams: env i's generator is seeded by (seed, this, i)

# ControllerEnv.state_dict(): the env's own arrays that decide its future (besides the sim's, the rng's and the
# few below). The last ones are _read()'s copies: a push changes qvel after _read(), so until the next step
# they are not what _read() would compute from the sim state.
STATE_ARRAYS = ("t", "bezier_pairs", "command", "resample_timer", "push_timer", "desired_yaw", "friction",
                "latched_world", "was_swing", "is_swing", "phi", "target_fp", "action", "last_action", "targets",
                "_actor_obs", "_priv_obs",
                "rpy", "q", "dq", "lin_vel_yaw", "sensordata_feet", "contact", "trunk_contact", "foot_fp")
STATE_ARRAYS_IN_PLACE = ("_episode_length", "_episode_sum_rows")  # others hold views of these


def columns(idx: np.ndarray) -> np.ndarray | slice:
    """idx as a slice when it is evenly spaced: reading array[:, slice] is a view, not a gather."""
    idx = np.asarray(idx)
    step = int(idx[1] - idx[0]) if len(idx) > 1 else 1
    if len(idx) and step > 0 and np.array_equal(idx, idx[0] + step * np.arange(len(idx))):
        return slice(int(idx[0]), int(idx[-1]) + 1, step)
    return idx


@dataclass(frozen=True)
class ControllerEnvConfig:
    robot: RobotSpec
    sim: SimSpec
    gait: GaitSpec
    residual: ResidualSpec
    task: LocomotionTask
    observation: ObservationSpec
    randomization: RandomizationSpec
    num_envs: int
    seed: int = 0
    # Below: not spec fields of the controller job; set by planner envs and evaluation domains.
    objects: tuple[SceneObject, ...] = ()
    explicit_pd: bool = False  # PD every physics step in Python on torque motors (gazebo-like)
    zero_torque_speed_rad_s: tuple[float, ...] | None = None  # torque-speed limit (explicit PD only)
    stall_torque_scale: float = 1.0
    latency_s: float = 0.0  # targets reach the actuators this late (plus any randomised latency)
    resample_goals: bool = True  # False: the goal comes from set_goals() (a planner)
    shared_clock: bool = False  # reset envs join the others' gait clock (planners step all envs in sync)
    place_objects: Callable | None = field(default=None, compare=False)  # (env ids, qpos (k, nq), rng) -> None
    leg_floor_contacts: bool = False  # contact sensors thigh/calf-floor (hilma.sim.scene; the baselines' collision)
    per_env_models: bool = False  # one MjModel per env even without dynamics randomization (a task's per-env masses)
    # Each env draws its random numbers (starts, goals, observation noise, pushes) from a generator of its own, so
    # that what one env does (restarts, falls) never shifts another's: the evaluation protocol's attempts. Off:
    # one generator for the batch (training; the shipped policies were trained so).
    per_env_streams: bool = False
    edit_scene: Callable | None = field(default=None, compare=False)  # (MjSpec) -> None before compiling (stones)

    @classmethod
    def for_job(cls, spec: JobSpec, num_envs: int, **overrides) -> "ControllerEnvConfig":
        """The env of a controller job `spec` (the one place that assembles it from a spec); `overrides` replace
        fields for evaluations and planner envs."""
        stage = spec.stage
        fields = dict(robot=spec.robot, sim=spec.sim, gait=spec.gait, residual=spec.residual, task=stage.task,
                      observation=stage.observation, randomization=stage.randomization, num_envs=num_envs,
                      seed=spec.seed)
        return cls(**{**fields, **overrides})


class ControllerEnv(VecEnv):
    """Goals (Bezier points of both diagonal pairs + CPG command) are resampled every 10 s per env."""

    device = "cpu"  # rsl-rl reads env.device; the env is numpy on the CPU

    def __init__(self, cfg: ControllerEnvConfig):
        self.cfg = cfg
        self.num_envs = n = cfg.num_envs
        robot, sim = cfg.robot, cfg.sim
        self.dt = sim.policy_dt_s
        self.max_episode_length = int(round(cfg.task.episode_length_s / self.dt))
        # Steps since each env's reset: numpy for the env, shared with the torch view rsl-rl reads and sets.
        self._episode_length = np.zeros(n, dtype=np.int64)
        self._episode_length_view = torch.from_numpy(self._episode_length)
        self.rng = np.random.default_rng(cfg.seed)
        self._env_rngs = PerEnvStreams(cfg.seed, PER_ENV_STREAM, n) if cfg.per_env_streams else None

        self.model = build_scene(robot, sim, cfg.objects, actuation="motor" if cfg.explicit_pd else "position",
                                 leg_floor_contacts=cfg.leg_floor_contacts, edit=cfg.edit_scene)
        self.index = robot_index(self.model, robot)
        per_env = cfg.randomization.dynamics.enabled or cfg.per_env_models
        if cfg.explicit_pd:
            self.sim = ExplicitPDSim(
                self.model, n, threads=sim.threads, seed=cfg.seed, per_env_models=per_env,
                kp=robot.kp_nm_per_rad, kd=robot.kd_nms_per_rad,
                torque_limit=np.asarray(robot.torque_limit_nm) * cfg.stall_torque_scale,
                zero_torque_speed=cfg.zero_torque_speed_rad_s,
                joint_qpos=self.index.joint_qpos, joint_dof=self.index.joint_dof, base_body=robot.base_body,
                warmstart=sim.warmstart)
        else:
            if sim.warmstart != "cold":
                raise NotImplementedInHilma("sim.warmstart: carried is built for explicit PD (the gazebo-like "
                                            "suites) only; the training sim steps a policy step per batched call")
            self.sim = BatchedSim(self.model, n, threads=sim.threads, seed=cfg.seed, per_env_models=per_env,
                                  base_body=robot.base_body)
        self.latency_steps = int(round(cfg.latency_s / sim.timestep_s))
        self.sim.set_latency(None, self.latency_steps)
        self.nj = len(robot.joint_names)
        self.num_actions = self.nj
        self.home_qpos = home_qpos(self.model, robot, self.index)
        self.default_q = np.asarray(robot.default_joint_pos_rad)
        # Gravity compensation: plain PD on the pose sags ~5 cm; tau/kp restores the nominal height.
        self.q_gravity_offset = stance_targets(self.model, robot, self.index) - self.default_q
        self.joint_low = self.index.joint_range[:, 0]
        self.joint_high = self.index.joint_range[:, 1]
        self.kp, self.kd = robot.kp_nm_per_rad, robot.kd_nms_per_rad
        self.torque_limit = np.asarray(robot.torque_limit_nm)
        self._neg_torque_limit = -self.torque_limit
        self._joint_qpos_cols, self._joint_dof_cols = columns(self.index.joint_qpos), columns(self.index.joint_dof)
        self.res_low = np.asarray(cfg.residual.lows())
        self.res_high = np.asarray(cfg.residual.highs())
        self.cmd_low, self.cmd_high = np.array(cfg.gait.command_lows()), np.array(cfg.gait.command_highs())

        self.actor_layout = spaces.controller_actor_layout(robot, cfg.observation)
        self.priv_layout = spaces.controller_privileged_layout(robot)
        self.hist = cfg.observation.history_steps

        self.t = np.zeros(n)  # per-env gait clock (s)
        self.clock = 0.0  # time since construction (s); the shared gait clock when cfg.shared_clock
        self.bezier_pairs = np.zeros((n, 2, 7))
        self.command = np.zeros((n, 3))
        self.foot_refs = FootReferences(self.command, pair_params_to_legs(self.bezier_pairs),
                                        period_s=cfg.gait.period_s, step_height_m=cfg.gait.step_height_m,
                                        stance_z_m=cfg.robot.foot_radius_m, neutral_xy=NEUTRAL_FOOT_XY)
        self.resample_timer = np.zeros(n)
        self.push_timer = np.zeros(n)
        self.desired_yaw = np.zeros(n)
        self.friction = np.ones(n)
        self.latched_world = np.zeros((n, 4, 3))
        # latched_world in the footprint frame, from the end of the last step; None once _read() has run since
        # (a reset, or a state written through sim.reset() and read): then target_fp_next recomputes it.
        self._latched_fp: np.ndarray | None = None
        self.was_swing = np.zeros((n, 4), dtype=bool)
        self._refs_ahead: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # see _update_targets_fp
        self.is_swing = np.zeros((n, 4), dtype=bool)
        self.phi = np.zeros(n)
        self.target_fp = np.zeros((n, 4, 3))
        self.action = np.zeros((n, self.nj))
        self.last_action = np.zeros((n, self.nj))
        self.targets = np.tile(self.default_q, (n, 1))
        # The observation vectors live in float32 buffers laid out as spaces says: the histories shift in
        # place there, and each step writes only the newest parts (no concatenation per step).
        self._actor_obs = np.zeros((n, self.actor_layout.size), dtype=np.float32)
        self._actor_slices = self.actor_layout.slices()
        self._priv_obs = np.zeros((n, self.priv_layout.size), dtype=np.float32)
        self._priv_slices = self.priv_layout.slices()
        feet = self.cfg.robot.foot_site_names
        self._foot_pos_cols = self.sim.sensor_columns([f"{s}_pos" for s in feet])
        self._foot_touch_cols = columns(self.sim.sensor_columns([f"{s}_touch" for s in feet]))
        # Reward terms are summed as one (terms, N) array per step; episode_sums names its rows.
        self._reward_terms = [(terms.REWARD_TERMS[k], t.params) for k, t in cfg.task.rewards.items()]
        self._reward_weights = np.array([t.weight for t in cfg.task.rewards.values()])[:, None]
        self._episode_sum_rows = np.zeros((len(cfg.task.rewards), n))
        self.episode_sums = dict(zip(cfg.task.rewards, self._episode_sum_rows))
        self.nan_resets = 0
        self._nan_resets_logged = (0, torch.tensor(0.0))  # the count and its tensor, rebuilt when it changes
        self.extras: dict = {}
        self.reset_all()

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """(N,) policy steps since each env's reset (a torch view of the env's own counter)."""
        return self._episode_length_view

    @episode_length_buf.setter
    def episode_length_buf(self, value) -> None:
        # rsl-rl assigns random lengths at the start of training (init_at_random_ep_len).
        self._episode_length[:] = torch.as_tensor(value).detach().cpu().numpy()

    # ------------------------------------------------------------------ set-up helpers

    def _uniform(self, ids, low, high, shape: tuple[int, ...] = ()) -> np.ndarray:
        """(len(ids), *shape) uniform draws for envs ids: from the batch's generator, or each env's own
        (ControllerEnvConfig.per_env_streams)."""
        if self._env_rngs is None:
            return self.rng.uniform(low, high, size=(len(ids), *shape))
        return self._env_rngs.uniform(ids, low, high, shape)

    def _random(self, ids) -> np.ndarray:
        if self._env_rngs is None:
            return self.rng.random(len(ids))
        return self._env_rngs.random(ids)

    def _sample_goals(self, ids: np.ndarray) -> None:
        tr = self.cfg.randomization.task
        pairs = self._uniform(ids, self.res_low, self.res_high, (2, 7))
        pairs[self._random(ids) < tr.zero_residual_prob] = 0.0
        cmd = self._uniform(ids, self.cmd_low, self.cmd_high, (3,))
        cmd[self._random(ids) < tr.zero_command_prob] = 0.0
        self.bezier_pairs[ids] = pairs
        self.command[ids] = cmd
        self.foot_refs.update(ids, cmd, pair_params_to_legs(pairs))
        self.resample_timer[ids] = tr.resample_interval_s
        self.desired_yaw[ids] = self.rpy[ids, 2]  # both callers run _read() on the current state first

    def _randomize_dynamics(self, ids: np.ndarray) -> None:
        dyn = self.cfg.randomization.dynamics
        if not dyn.enabled:
            return
        u = lambda r: self._uniform(ids, r.low, r.high)  # noqa: E731
        self.friction[ids] = u(dyn.friction)
        self.sim.set_model_params(ids, kp_scale=u(dyn.kp_scale), kd_scale=u(dyn.kd_scale),
                                  friction_scale=self.friction[ids], base_mass_add_kg=u(dyn.base_mass_add_kg))
        self.push_timer[ids] = self._uniform(ids, 0.5, 1.0) * dyn.push_interval_s
        if dyn.latency_s.high > 0:
            drawn = np.round(u(dyn.latency_s) / self.cfg.sim.timestep_s).astype(np.int64)
            self.sim.set_latency(ids, self.latency_steps + drawn)

    # ------------------------------------------------------------------ state readout

    def _rpy(self) -> np.ndarray:
        return quat_to_rpy(self.sim.qpos[:, 3:7])

    def _references(self, ids: np.ndarray | slice = slice(None),
                    t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CPG + Bezier foot references (footprint frame) of envs `ids` at their gait clock (or at `t`):
        (ref, is_swing, phi)."""
        phi = gait_phase(self.t[ids] if t is None else t, self.cfg.gait.period_s)
        ref, is_swing, _ = self.foot_refs.at(phi, ids)
        return ref, is_swing, phi

    def _read(self) -> None:
        qpos, qvel = self.sim.qpos, self.sim.qvel
        self._latched_fp = None
        self.rpy = self._rpy()
        self.base_xy = qpos[:, :2]
        self.base_z = qpos[:, 2]
        self.frame = YawFrame.of(self.base_xy, self.rpy[:, 2])
        # copies: the sim overwrites its state in place at the next step
        self.q = qpos[:, self._joint_qpos_cols].copy()
        self.dq = qvel[:, self._joint_dof_cols].copy()
        self.ang_vel = self.sim.sensor("imu_gyro")
        lin_world = qvel[:, :3]
        self.lin_vel_yaw = np.concatenate([self.frame.vectors_from_world(lin_world[:, :2]), lin_world[:, 2:3]], 1)
        sd = self.sim.sensordata
        self.sensordata_feet = sd[:, self._foot_pos_cols].reshape(self.num_envs, -1, 3)
        self.contact = sd[:, self._foot_touch_cols] > TOUCH_THRESHOLD_N
        self.trunk_contact = self.sim.sensor("trunk_touch")[:, 0] > TOUCH_THRESHOLD_N
        self.foot_fp = self.frame.points_from_world(self.sensordata_feet)

    def _update_targets_fp(self) -> None:
        # The IK feedforward computed these references one step ahead, at this very clock and command.
        ref, is_swing, phi = self._refs_ahead if self._refs_ahead is not None else self._references()
        self._refs_ahead = None
        touchdown = self.was_swing & ~is_swing
        # Stance feet should not move: their reference is where the foot touched down (world frame).
        np.copyto(self.latched_world, self.sensordata_feet, where=touchdown[..., None])
        self._latched_fp = self.frame.points_from_world(self.latched_world)
        self.target_fp = np.where(is_swing[..., None], ref, self._latched_fp)
        self.is_swing, self.phi = is_swing, phi
        self.was_swing = is_swing.copy()

    # ------------------------------------------------------------------ reset

    def reset_all(self) -> None:
        self._reset(np.arange(self.num_envs))

    def reset_envs(self, ids: np.ndarray) -> None:
        """Start new episodes in these envs now (planners end episodes on their own terms)."""
        self._reset(np.asarray(ids, dtype=np.int64))

    def _reset(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        k = len(ids)
        qpos = np.tile(self.home_qpos, (k, 1))
        qpos[:, 2] = self.cfg.robot.nominal_base_height_m + 0.01
        yaw = self._uniform(ids, -np.pi, np.pi)
        qpos[:, 3:7] = np.stack([np.cos(yaw / 2), np.zeros(k), np.zeros(k), np.sin(yaw / 2)], axis=1)
        qpos[:, self.index.joint_qpos] += self._uniform(ids, -0.05, 0.05, (self.nj,))
        ctrl = np.tile(self.default_q + self.q_gravity_offset, (k, 1))
        if self.cfg.place_objects is not None:
            self.cfg.place_objects(ids, qpos, self.rng)
        self._randomize_dynamics(ids)
        self.sim.reset(ids, qpos, np.zeros((k, self.model.nv)), ctrl)
        if self.cfg.shared_clock:
            self.t[ids] = self.clock
        else:
            self.t[ids] = self._uniform(ids, 0, self.cfg.gait.period_s)
        self._episode_length[ids] = 0
        self.action[ids] = 0
        self.last_action[ids] = 0
        self.targets[ids] = ctrl
        self._read()
        self._sample_goals(ids)
        self.latched_world[ids] = self.sensordata_feet[ids]
        # A new episode's stance feet hold where they stand; only the reset envs need new references.
        ref, is_swing, phi = self._references(ids)
        self.was_swing[ids] = self.is_swing[ids] = is_swing
        self.phi[ids] = phi
        latched_fp = world_to_footprint(self.latched_world[ids], self.base_xy[ids], self.rpy[ids, 2])
        self.target_fp[ids] = np.where(is_swing[..., None], ref, latched_fp)
        # the batch's generator draws for every env, as the shipped policies were trained; per-env streams only the
        # reset envs' own
        proprio = self._proprio()[ids] if self._env_rngs is None else self._proprio(ids)
        self._actor_obs[ids, self._actor_slices["proprio_history"]] = np.tile(proprio, self.hist + 1)
        if self.hist:
            self._actor_obs[ids, self._actor_slices["action_history"]] = 0.0

    # ------------------------------------------------------------------ observations

    def _proprio(self, ids: np.ndarray | None = None) -> np.ndarray:
        """The noisy proprioception of envs ids (None = all)."""
        nz = self.cfg.observation.noise
        rows = range(self.num_envs) if ids is None else ids
        u = lambda w, d: self._uniform(rows, -w, w, (d,)) if w > 0 else 0.0  # noqa: E731
        sel = slice(None) if ids is None else ids
        return np.concatenate([self.rpy[sel] + u(nz.attitude_rad, 3), self.ang_vel[sel] + u(nz.ang_vel_rad_s, 3),
                               self.q[sel] + u(nz.joint_pos_rad, self.nj),
                               self.dq[sel] + u(nz.joint_vel_rad_s, self.nj)], 1)

    def _push_history(self, block: str, newest: np.ndarray) -> None:
        """Shift a history block of the actor observation one step older and write the newest entry first."""
        sl, k = self._actor_slices[block], newest.shape[1]
        buf = self._actor_obs
        buf[:, sl.start + k:sl.stop] = buf[:, sl.start:sl.stop - k]  # overlapping: numpy copies via a temporary
        buf[:, sl.start:sl.start + k] = newest

    def _observations(self) -> TensorDict:
        n, actor, sl = self.num_envs, self._actor_obs, self._actor_slices
        if self.cfg.observation.phase:
            col = sl["phase_sin_cos"].start
            actor[:, col] = np.sin(self.phi)
            actor[:, col + 1] = np.cos(self.phi)
        actor[:, sl["bezier_params"]] = self.bezier_pairs.reshape(n, -1)
        actor[:, sl["command"]] = self.command
        groups = {"policy": torch.from_numpy(actor.copy())}
        if self.cfg.observation.privileged_critic:
            priv, ps = self._priv_obs, self._priv_slices
            priv[:, ps["base_lin_vel"]] = self.lin_vel_yaw
            priv[:, ps["base_height"]] = self.base_z[:, None]
            priv[:, ps["foot_pos_footprint"]] = self.foot_fp.reshape(n, -1)
            priv[:, ps["foot_ref_footprint"]] = self.target_fp.reshape(n, -1)
            priv[:, ps["foot_contact"]] = self.contact
            priv[:, ps["friction"]] = self.friction[:, None]
            groups["privileged"] = torch.from_numpy(priv.copy())
        return TensorDict(groups, batch_size=[n])

    def get_observations(self) -> TensorDict:
        return self._observations()

    # ------------------------------------------------------------------ step

    def _joint_targets(self, action: np.ndarray) -> np.ndarray:
        base = self.default_q
        if self.cfg.task.action_feedforward == "reference_ik":
            # IK of the next reference (one policy step ahead) with the current base height and tilt.
            feet_base = footprint_to_base(self.target_fp_next(), self.base_z, self.rpy[:, 0], self.rpy[:, 1])
            base = joint_targets_from_feet(feet_base)
        targets = base + self.q_gravity_offset + self.cfg.robot.action_scale_rad * action
        return np.clip(targets, self.joint_low, self.joint_high)

    def target_fp_next(self) -> np.ndarray:
        self._refs_ahead = self._references(t=self.t + self.dt)
        ref, is_swing, _ = self._refs_ahead
        latched_fp = self._latched_fp
        if latched_fp is None:
            latched_fp = self.frame.points_from_world(self.latched_world)
        # A foot about to touch down keeps its swing reference; one about to lift off its stance point.
        return np.where(is_swing[..., None], ref, np.where(self.is_swing[..., None], ref, latched_fp))

    def step(self, actions: torch.Tensor):
        clip = self.cfg.task.action_clip
        a = np.clip(actions.detach().cpu().numpy().astype(np.float64), -clip, clip)
        self.last_action, self.action = self.action, a
        self.targets = self._joint_targets(a)
        bad = self.sim.step(self.targets, self.cfg.sim.substeps)
        self.t += self.dt
        self.clock += self.dt
        self._episode_length += 1
        self.resample_timer -= self.dt
        self._read()
        self._update_targets_fp()
        self.desired_yaw = wrap_angle(self.desired_yaw + self.command[:, 2] * self.dt)

        state = terms.LocoState(
            foot_pos_fp=self.foot_fp, foot_target_fp=self.target_fp, is_swing=self.is_swing, rpy=self.rpy,
            ang_vel_body=self.ang_vel, lin_vel_yaw=self.lin_vel_yaw, base_height=self.base_z,
            command=self.command, yaw_error=wrap_angle(self.desired_yaw - self.rpy[:, 2]), action=a,
            last_action=self.last_action,
            # PD torque at the step's end toward the commanded targets (any latency has passed by then)
            torque=np.minimum(np.maximum(self.kp * (self.targets - self.q) - self.kd * self.dq,
                                         self._neg_torque_limit), self.torque_limit),  # np.clip, less overhead
            trunk_contact=self.trunk_contact)
        weighted = self._reward_weights * np.stack([fn(state, **params) for fn, params in self._reward_terms])
        reward = np.zeros(self.num_envs)
        for row in weighted:  # one by one from zero, in the spec's order (sum() may add pairwise)
            reward += row
        self._episode_sum_rows += weighted
        terminated, term_counts = self._terminations(state)
        bad = self._guard_nonfinite(reward, bad)
        done, time_out = self._end_step(terminated, bad, a)

        ids = np.nonzero(done)[0]
        episode = {}
        if len(ids):
            episode = self._episode_log(ids, time_out, term_counts)
            self._reset(ids)
        if self._nan_resets_logged[0] != self.nan_resets:
            self._nan_resets_logged = (self.nan_resets, torch.tensor(float(self.nan_resets)))
        episode["Sim/nan_resets_total"] = self._nan_resets_logged[1]
        self._resample_and_push()
        # torch.from_numpy wraps without a dispatcher round trip (each torch op costs tens of us here).
        self.extras = {"time_outs": torch.from_numpy(time_out & ~terminated & ~bad), "log": episode}
        return (self._observations(), torch.from_numpy(reward.astype(np.float32)),
                torch.from_numpy(done.astype(np.int64)), self.extras)

    def _guard_nonfinite(self, reward: np.ndarray, bad: np.ndarray) -> np.ndarray:
        """Simulator instability: such an env gets reward 0 and is reset and counted; training never crashes.
        The sim flags non-finite states itself; a non-finite reward is flagged here. Returns the envs."""
        bad = bad | ~np.isfinite(reward)
        reward[bad] = 0.0
        self.nan_resets += int(bad.sum())
        return bad

    def _end_step(self, terminated: np.ndarray, bad: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(done, time_out) of this step, with the observation histories pushed."""
        time_out = self._episode_length >= self.max_episode_length
        done = terminated | time_out | bad
        self._push_history("proprio_history", self._proprio())
        if self.hist:
            self._push_history("action_history", a)
        return done, time_out

    def _terminations(self, state) -> tuple[np.ndarray, dict[str, float]]:
        """Which envs a termination term ends (any of them), and how many each term ended (for the log)."""
        terminated = np.zeros(self.num_envs, dtype=bool)
        counts: dict[str, float] = {}
        for name, params in self.cfg.task.terminations.items():
            hit = terms.TERMINATION_TERMS[name](state, **params)
            counts[name] = float(hit.sum())
            terminated |= hit
        return terminated, counts

    def _episode_log(self, ids: np.ndarray, time_out: np.ndarray, term_counts: dict[str, float]) -> dict:
        """Per-term reward rates and termination shares of the episodes ending now (ids); their sums restart."""
        episode = {}
        dur = np.maximum(self._episode_length[ids] * self.dt, self.dt)
        for name, row in self.episode_sums.items():
            episode[f"Episode_Reward/{name}"] = torch.tensor(float(np.mean(row[ids] / dur)))
            row[ids] = 0.0
        for name, count in term_counts.items():
            episode[f"Episode_Termination/{name}"] = torch.tensor(count / len(ids))
        episode["Episode_Termination/time_out"] = torch.tensor(float(time_out[ids].mean()))
        return episode

    # ------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict:
        """Everything that decides this env's future, as tensors and plain values (a weights_only checkpoint):
        the sim (physics state, sensordata, ctrl, latencies, per-env randomized models), episode counters,
        goals and their foot references, timers, gait clocks, touchdown points, observation histories, actions,
        the rng and the NaN-reset count. load_state_dict() of an env of the same config goes on bit for bit
        as this one would. Not the evaluation protocol's per-env streams (`per_env_streams`): evaluations are
        never checkpointed, an interrupted one runs again."""
        return {
            "num_envs": self.num_envs, "sim": self.sim.state_dict(), "rng": rng_state(self.rng),
            "clock": self.clock, "nan_resets": self.nan_resets,
            "arrays": {k: array_state(getattr(self, k)) for k in STATE_ARRAYS + STATE_ARRAYS_IN_PLACE},
            "foot_refs": {"terms": [array_state(x) for x in self.foot_refs.terms],
                          "points": array_state(self.foot_refs.points)},
            "latched_fp": array_state(self._latched_fp),
            "refs_ahead": None if self._refs_ahead is None else [array_state(x) for x in self._refs_ahead],
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict() of an env of this config; ValueError (and nothing changed) if it does not fit."""
        if int(state["num_envs"]) != self.num_envs:
            raise ValueError(f"an env state of {int(state['num_envs'])} envs does not fit this env of "
                             f"{self.num_envs} envs")
        arrays = {k: state_array(v) for k, v in state["arrays"].items()}
        missing = set(STATE_ARRAYS + STATE_ARRAYS_IN_PLACE) - set(arrays)
        if missing:
            raise ValueError(f"the env state has no {sorted(missing)}")
        for k in STATE_ARRAYS + STATE_ARRAYS_IN_PLACE:
            mine = getattr(self, k)
            if arrays[k].shape != mine.shape or arrays[k].dtype != mine.dtype:
                raise ValueError(f"env state {k!r}: {arrays[k].dtype}{arrays[k].shape}, this env has "
                                 f"{mine.dtype}{mine.shape}")
        terms_ = [state_array(x) for x in state["foot_refs"]["terms"]]
        points = state_array(state["foot_refs"]["points"])
        if [x.shape for x in terms_] != [x.shape for x in self.foot_refs.terms] or \
                points.shape != self.foot_refs.points.shape:
            raise ValueError("the env state's foot references do not fit this env")
        latched_fp, ahead = state_array(state["latched_fp"]), state["refs_ahead"]
        rng, clock, nan_resets = state["rng"], float(state["clock"]), int(state["nan_resets"])
        self.sim.load_state_dict(state["sim"])
        self._read()  # the views of the restored sim state (base position, gyro, frame); then the saved copies
        for k in STATE_ARRAYS:
            setattr(self, k, arrays[k])
        for k in STATE_ARRAYS_IN_PLACE:
            getattr(self, k)[...] = arrays[k]
        for mine, saved in zip(self.foot_refs.terms, terms_):
            mine[...] = saved
        self.foot_refs.points[...] = points
        self._latched_fp = latched_fp
        self._refs_ahead = None if ahead is None else tuple(state_array(x) for x in ahead)
        set_rng_state(self.rng, rng)
        self.clock = clock
        self.nan_resets = nan_resets
        self._nan_resets_logged = (self.nan_resets, torch.tensor(float(self.nan_resets)))

    def set_goals(self, bezier_pairs: np.ndarray, command: np.ndarray) -> None:
        """A planner's goal for every env: Bezier points (N,2,7) of both pairs and the CPG command (N,3)."""
        self.bezier_pairs[:] = bezier_pairs
        self.command[:] = command
        self.foot_refs.update(slice(None), self.command, pair_params_to_legs(self.bezier_pairs))
        self._refs_ahead = None

    def _resample_and_push(self) -> None:
        due = np.nonzero(self.resample_timer <= 0)[0] if self.cfg.resample_goals else ()
        if len(due):
            self._sample_goals(due)
        dyn = self.cfg.randomization.dynamics
        if dyn.enabled and dyn.push_max_vel_m_s > 0:
            self.push_timer -= self.dt
            push = np.nonzero(self.push_timer <= 0)[0]
            if len(push):
                dv = np.zeros((len(push), 3))
                dv[:, :2] = self._uniform(push, -dyn.push_max_vel_m_s, dyn.push_max_vel_m_s, (2,))
                self.sim.apply_base_velocity_kick(push, dv)
                self.push_timer[push] = dyn.push_interval_s
