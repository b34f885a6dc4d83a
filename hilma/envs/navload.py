"""The NavLoad planner env: a planner sets Bezier points + CPG command; a frozen controller walks and pushes."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np
import torch

from hilma.compile import spaces
from hilma.envs import navload_terms as terms
from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.envs.planner_step import GoalMap, common_observation, run_swing_phase
from hilma.learn.controller_policy import ControllerPolicy
from hilma.envs.frames import quat_to_rpy, rotate_yaw
from hilma.envs.load_noise import LoadTagNoise
from hilma.envs.recording import AttemptRecorder
from hilma.sim.scene import SceneObject
from hilma.spec.experiment import PLANNER_RANDOMIZATION, TRAIN_DOMAIN
from hilma.spec.job import JobSpec
from hilma.spec.gait import GaitSpec
from hilma.spec.observation import ObservationSpec
from hilma.spec.randomization import RandomizationSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.suite import NavLoadSuite
from hilma.spec.tasks.navload import NavLoadTask
from hilma.storage import array_state, rng_state, set_rng_state, state_array

LOAD = "load"


@dataclass(frozen=True)
class NavLoadDomain:
    """Where the planner acts: the training sim, or a suite's (gazebo-like) physics and sensing."""

    name: str
    sim: SimSpec
    load_size_m: tuple[float, float, float]
    load_mass_kg: float
    load_friction: float
    load_chamfer: bool = False
    explicit_pd: bool = False
    zero_torque_speed_rad_s: tuple[float, ...] | None = None
    stall_torque_scale: float = 1.0
    latency_s: float = 0.0
    noise_far_std_m: float = 0.0
    noise_near_std_m: float = 0.0
    noise_near_radius_m: float = 0.6
    trunk_contact_is_fall: bool = True  # the controller's base_contact termination (training: as trained)
    load_solref: tuple[float, float] | None = None  # the load's contact stiffness (None: MuJoCo's default)
    load_floor_friction: float | None = None  # the load-floor contact's friction (None: the larger of the two geoms')
    load_floor_friction_range: tuple[float, float] | None = None  # drawn per episode instead (the training sim's)

    @classmethod
    def training(cls, sim: SimSpec, task: NavLoadTask, protocol: bool = False) -> "NavLoadDomain":
        """The training sim of `task`; `protocol`: as an evaluation meets it, the same for every planner (no
        load-floor friction drawn: the load meets the floor as a planner trained without the draw met it)."""
        drawn = None if protocol else task.load_floor_friction
        if drawn is None:
            return cls("train", sim, task.load_size_m, task.load_mass_kg, task.load_friction)
        # the scene gets the load-floor pair (at the range's top) that each episode then sets in its env's model
        return cls("train", sim, task.load_size_m, task.load_mass_kg, task.load_friction,
                   load_floor_friction=drawn.high, load_floor_friction_range=drawn.as_tuple())

    @classmethod
    def named(cls, name: str, spec: JobSpec, task: NavLoadTask, suite: NavLoadSuite | None = None,
              protocol: bool = False) -> "NavLoadDomain":
        """The training sim of a planner job's `spec` ('train'; `protocol`: as evaluations meet it), or a suite's
        domain (given, or the spec's own)."""
        if name == TRAIN_DOMAIN:
            return cls.training(spec.sim, task, protocol)
        return cls.from_suite(suite or spec.suite(name))

    @classmethod
    def from_suite(cls, suite: NavLoadSuite) -> "NavLoadDomain":
        return cls(suite.name, suite.sim, suite.load_size_m, suite.load_mass_kg, suite.load_friction,
                   load_chamfer=suite.load_chamfer, explicit_pd=suite.explicit_pd,
                   zero_torque_speed_rad_s=suite.zero_torque_speed(),
                   stall_torque_scale=suite.motor.stall_torque_scale, latency_s=suite.action_latency_s,
                   noise_far_std_m=suite.position_noise.far_std_m, noise_near_std_m=suite.position_noise.near_std_m,
                   noise_near_radius_m=suite.position_noise.near_radius_m,
                   trunk_contact_is_fall=suite.trunk_contact_is_fall, load_solref=suite.load_solref,
                   load_floor_friction=suite.load_floor_friction)

    def load_object(self) -> SceneObject:
        half = tuple(x / 2 for x in self.load_size_m)
        return SceneObject(name=LOAD, shape="chamfered_box" if self.load_chamfer else "box", size=half,
                           mass=self.load_mass_kg, pos=(1.0, 0.0, half[2] + 0.001), friction=self.load_friction,
                           rgba=(0.8, 0.45, 0.2, 1.0), solref=self.load_solref, floor_friction=self.load_floor_friction)


# "At rest" for NavLoadTask.end_at_rest in training: the suites' defaults.
REST_SPEED_M_S = NavLoadSuite.model_fields["rest_speed_m_s"].default
REST_S = NavLoadSuite.model_fields["rest_s"].default


@dataclass(frozen=True)
class Episode:
    """One NavLoad start: robot pose and load position in the world, the goal, all planar."""

    robot_xy_yaw: tuple[float, float, float]
    load_xy: tuple[float, float]
    goal_xy: tuple[float, float]


class AttemptMeasures:
    """Per env, an attempt's load measures, updated every controller step and frozen once the attempt has ended
    (a fall resets the robot within the step): the load's distance to the goal, its path length, its time at
    rest, and whether and when it entered the success disc. Both NavLoad protocol envs (planner, baseline) keep
    theirs here."""

    STATE = ("final_dist", "path_len", "rest_time", "entered", "entry_time", "last_xy")  # what a checkpoint keeps

    def __init__(self, num_envs: int, success_radius_m: float, rest_speed_m_s: float, dt_s: float):
        n = num_envs
        self.success_radius, self.rest_speed, self.dt = success_radius_m, rest_speed_m_s, dt_s
        self.final_dist = np.zeros(n)
        self.path_len = np.zeros(n)
        self.rest_time = np.zeros(n)
        self.entered = np.zeros(n, dtype=bool)
        self.entry_time = np.full(n, np.nan)
        self.last_xy = np.zeros((n, 2))

    def start(self, ids: np.ndarray, load_xy: np.ndarray, dist: np.ndarray) -> None:
        self.final_dist[ids] = dist[ids]
        self.path_len[ids] = 0.0
        self.rest_time[ids] = 0.0
        self.entered[ids] = False
        self.entry_time[ids] = np.nan
        self.last_xy[ids] = load_xy[ids]

    def track(self, live: np.ndarray, load_xy: np.ndarray, goal: np.ndarray, speed: np.ndarray,
              elapsed_s: np.ndarray) -> None:
        """After a controller step: update the envs still in their attempt (`live`)."""
        dist = np.linalg.norm(load_xy - goal, axis=1)
        moved = np.linalg.norm(load_xy - self.last_xy, axis=1)
        still = speed < self.rest_speed
        self.path_len = np.where(live, self.path_len + moved, self.path_len)
        self.rest_time = np.where(live, np.where(still, self.rest_time + self.dt, 0.0), self.rest_time)
        self.final_dist = np.where(live, dist, self.final_dist)
        newly = live & ~self.entered & (dist <= self.success_radius)
        self.entry_time[newly] = elapsed_s[newly]
        self.entered |= newly
        self.last_xy = np.where(live[:, None], load_xy, self.last_xy)

    def at_rest(self, rest_s: float) -> np.ndarray:
        return self.rest_time >= rest_s

    def info(self, rest_s: float) -> dict[str, np.ndarray]:
        """The step info keys the protocol reads."""
        return {"final_dist": self.final_dist.copy(), "at_rest": self.at_rest(rest_s),
                "entered": self.entered.copy(), "entry_time_s": self.entry_time.copy(),
                "path_len_m": self.path_len.copy()}


def place_episode(qpos: np.ndarray, ep: Episode, load_qpos: int, load_height_m: float) -> None:
    """Write an episode's start into one env's qpos row: the robot's planar pose, the load upright on the floor."""
    x, y, yaw = ep.robot_xy_yaw
    qpos[0:2] = (x, y)
    qpos[3:7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    qpos[load_qpos:load_qpos + 2] = ep.load_xy
    qpos[load_qpos + 2] = load_height_m / 2 + 0.001
    qpos[load_qpos + 3:load_qpos + 7] = (1.0, 0.0, 0.0, 0.0)


class NavLoadEnv:
    """Batched planner env. Actions in [-1, 1]^17 map linearly onto the residual and command ranges."""

    def __init__(self, *, robot: RobotSpec, gait: GaitSpec, residual: ResidualSpec, task: NavLoadTask,
                 observation: ObservationSpec, controller: JobSpec,
                 controller_policy: Callable[[torch.Tensor], torch.Tensor],
                 domain: NavLoadDomain, num_envs: int = 1, seed: int = 0,
                 randomization: RandomizationSpec | None = None, episode_length_s: float | None = None,
                 success_radius_m: float | None = None, end_at_rest: bool = False,
                 rest_speed_m_s: float = REST_SPEED_M_S, rest_s: float = REST_S,
                 episodes: list[Episode] | None = None):
        self.task, self.domain = task, domain
        self.num_envs = n = num_envs
        self.rng = np.random.default_rng(seed + 7919)
        self.policy = controller_policy
        self.episodes = episodes  # fixed starts (evaluation protocol); None = sample from the task
        self.next_episode = 0
        # The evaluation protocol's attempts end (terminated) once the load, having entered the success disc, has
        # been at rest (speed < rest_speed_m_s for rest_s); training episodes run to their length.
        self.end_at_rest, self.rest_speed, self.rest_s = end_at_rest or task.end_at_rest, rest_speed_m_s, rest_s
        self.success_radius = success_radius_m if success_radius_m is not None else task.success_radius_m
        if randomization is None:  # a fixed domain: evaluation, collection, or a target domain
            randomization = PLANNER_RANDOMIZATION
        controller_task = controller.stage.task
        if not domain.trunk_contact_is_fall:
            controller_task = controller_task.model_copy(update={"terminations": {
                k: v for k, v in controller_task.terminations.items() if k != "base_contact"}})
        self.ctrl = ControllerEnv(ControllerEnvConfig.for_job(
            controller, n, robot=robot, sim=domain.sim, gait=gait, residual=residual, task=controller_task,
            randomization=randomization, seed=seed,
            objects=(domain.load_object(),), explicit_pd=domain.explicit_pd,
            zero_torque_speed_rad_s=domain.zero_torque_speed_rad_s, stall_torque_scale=domain.stall_torque_scale,
            latency_s=domain.latency_s, resample_goals=False, shared_clock=True, place_objects=self._place,
            per_env_streams=episodes is not None, per_env_models=domain.load_floor_friction_range is not None))
        m = self.ctrl.model
        jid = m.joint(f"{LOAD}_root").id
        self.load_qpos = int(m.jnt_qposadr[jid])
        self.load_dof = int(m.jnt_dofadr[jid])
        self.action_to_goal = GoalMap(self.ctrl.cfg.residual, self.ctrl.cfg.gait)
        self.obs_layout = spaces.planner_obs_layout(task, observation)
        self.act_dim = spaces.planner_action_layout().size
        self.obs_dim = self.obs_layout.size
        self.dt_ctrl = self.ctrl.dt
        self.swing_period = gait.swing_period_s
        self.max_ctrl_steps = math.ceil(self.swing_period / self.dt_ctrl) + 1
        self.max_planner_steps = int(math.ceil((episode_length_s or task.episode_length_s) / self.swing_period))
        self.goal = np.zeros((n, 2))
        self.steps = np.zeros(n, dtype=np.int64)
        self.elapsed_s = np.zeros(n)
        self.prev_dist = np.zeros(n)
        self.prev_robot_load_dist = np.zeros(n)
        self.episode_ids = np.full(n, -1)
        self._load_floor_pair = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PAIR, f"{LOAD}_floor")
                                 if domain.load_floor_friction_range is not None else -1)
        self.load_floor_mu = np.full(n, np.nan)  # each env's episode's load-floor friction (load_floor_friction_range)
        # NavLoadTask.load_history_steps: the load as observed at the last H returned observations (world frame,
        # newest first); an episode's first observation fills its rows (load_history_fresh)
        self.load_history = np.zeros((n, task.load_history_steps, 2))
        self.load_history_fresh = np.ones(n, dtype=bool)
        self._observed_load_now = np.zeros((n, 2))
        self.attempt = AttemptMeasures(n, self.success_radius, self.rest_speed, self.dt_ctrl)
        self.load_noise = LoadTagNoise(domain.noise_far_std_m, domain.noise_near_std_m, domain.noise_near_radius_m,
                                       n, self.rng, seed, per_attempt=episodes is not None)
        self.recorder: AttemptRecorder | None = None  # set by an evaluation that makes a video
        self.reset()

    # ------------------------------------------------------------------ episodes

    def _sample_episode(self) -> Episode:
        t = self.task
        if self.episodes is not None:
            ep = self.episodes[self.next_episode % len(self.episodes)]
            self.next_episode += 1
            return ep
        yaw = self.rng.uniform(-0.3, 0.3)
        load = (t.robot_start_behind_load_m + self.rng.uniform(-0.1, 0.1), self.rng.uniform(-0.1, 0.1))
        ang = self.rng.uniform(-np.pi, np.pi)
        d = self.rng.uniform(t.goal_distance_m.low, t.goal_distance_m.high)
        return Episode((0.0, 0.0, yaw), load, (load[0] + d * np.cos(ang), load[1] + d * np.sin(ang)))

    def _place(self, ids: np.ndarray, qpos: np.ndarray, rng) -> None:
        """ControllerEnv reset hook: put robot, load and goal where this episode starts."""
        if not hasattr(self, "load_qpos"):
            return  # the controller env's first reset, inside its constructor: reset() follows
        for j, i in enumerate(ids):
            ep = self._sample_episode()
            if self.episodes is not None:
                self.episode_ids[i] = (self.next_episode - 1) % len(self.episodes)
            place_episode(qpos[j], ep, self.load_qpos, self.domain.load_size_m[2])
            self.goal[i] = ep.goal_xy
            if self._load_floor_pair >= 0:
                self._set_load_floor_friction(i, self.rng.uniform(*self.domain.load_floor_friction_range))

    def _set_load_floor_friction(self, i: int, mu: float) -> None:
        """Env i's load-floor contact slides at friction `mu` (both tangential directions) in its own model."""
        self.load_floor_mu[i] = mu
        if np.isfinite(mu):
            self.ctrl.sim.models[i].pair_friction[self._load_floor_pair, :2] = mu

    def close(self) -> None:
        self.ctrl.sim.close()

    # The SubprocEnv interface, in process: the step runs at step_wait.
    def step_async(self, action: np.ndarray) -> None:
        self._pending_action = action

    def step_wait(self):
        return self.step(self._pending_action)

    def reset(self) -> np.ndarray:
        self.ctrl.reset_all()
        self._start(np.arange(self.num_envs))
        return self.observe()

    def _start(self, ids: np.ndarray) -> None:
        self.steps[ids] = 0
        self.elapsed_s[ids] = 0.0
        self.prev_dist[ids] = self.load_goal_dist()[ids]
        self.prev_robot_load_dist[ids] = self.robot_load_dist()[ids]
        self.attempt.start(ids, self.load_xy(), self.prev_dist)
        self.load_noise.start(ids, self.episode_ids[ids])
        self.load_history_fresh[ids] = True

    def load_speed(self) -> np.ndarray:
        """Linear speed of the load's centre (m/s)."""
        return np.linalg.norm(self.ctrl.sim.qvel[:, self.load_dof:self.load_dof + 3], axis=1)

    # ------------------------------------------------------------------ checkpoints

    STATE_ARRAYS = ("goal", "steps", "elapsed_s", "prev_dist", "episode_ids")
    # Kept since end_at_rest (episodes that end on the attempt's measures), load_history_steps (the load's
    # sightings) and load_floor_friction (each env's draw): a checkpoint from before lacks them and resumes with the
    # distances recomputed, the attempts' measures restarted and the history restarted at the next observation.
    LATER_ARRAYS = ("prev_robot_load_dist", "load_history", "load_history_fresh", "load_floor_mu")

    def state_dict(self) -> dict:
        """This env's own state (goals, step counts, times, distances, episode ids, the load's sightings, each
        episode's load-floor friction, the next fixed episode, the rng of its starts and noise) and its controller
        env's (ControllerEnv.state_dict), as tensors. (The evaluation protocol's per-attempt noise streams are not in
        it: an evaluation is never resumed mid-way.)"""
        return {"num_envs": self.num_envs,
                "arrays": {k: array_state(getattr(self, k)) for k in self.STATE_ARRAYS + self.LATER_ARRAYS},
                "attempt": {k: array_state(getattr(self.attempt, k)) for k in AttemptMeasures.STATE},
                "next_episode": self.next_episode, "rng": rng_state(self.rng), "controller": self.ctrl.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict() of an env of this config (ValueError, nothing changed, if it does not fit)."""
        if int(state["num_envs"]) != self.num_envs:
            raise ValueError(f"a NavLoad env state of {int(state['num_envs'])} envs does not fit this env of "
                             f"{self.num_envs} envs")
        arrays = {k: state_array(state["arrays"][k]) for k in self.STATE_ARRAYS + self.LATER_ARRAYS
                  if k in state["arrays"]}
        attempt = {k: state_array(v) for k, v in (state.get("attempt") or {}).items() if k in AttemptMeasures.STATE}
        next_episode, rng = int(state["next_episode"]), state["rng"]
        for owner, items in ((self, arrays), (self.attempt, attempt)):
            for k, v in items.items():
                if v.shape != getattr(owner, k).shape:
                    raise ValueError(f"NavLoad env state {k!r}: shape {v.shape}, this env has "
                                     f"{getattr(owner, k).shape}")
        self.ctrl.load_state_dict(state["controller"])
        for k, v in arrays.items():
            setattr(self, k, v)
        for k, v in attempt.items():
            setattr(self.attempt, k, v)
        if "prev_robot_load_dist" not in arrays:
            self.prev_robot_load_dist = self.robot_load_dist()
        if "load_history" not in arrays:  # a checkpoint from before the history: it restarts at the next observation
            self.load_history_fresh[:] = True
        if self._load_floor_pair >= 0:
            for i in range(self.num_envs):
                self._set_load_floor_friction(i, self.load_floor_mu[i])
        self.next_episode = next_episode
        set_rng_state(self.rng, rng)

    # The SubprocEnv interface, in process.
    def get_state(self) -> dict:
        return self.state_dict()

    def set_state(self, state: dict) -> None:
        self.load_state_dict(state)

    # ------------------------------------------------------------------ readout

    def load_xy(self) -> np.ndarray:
        return self.ctrl.sim.qpos[:, self.load_qpos:self.load_qpos + 2].copy()

    def robot_xy(self) -> np.ndarray:
        return self.ctrl.sim.qpos[:, :2].copy()

    def load_goal_dist(self) -> np.ndarray:
        return np.linalg.norm(self.load_xy() - self.goal, axis=1)

    def robot_load_dist(self) -> np.ndarray:
        return np.linalg.norm(self.load_xy() - self.robot_xy(), axis=1)

    def _observed_load(self) -> np.ndarray:
        return self.load_noise.observe(self.load_xy(), self.robot_xy())

    def observe(self) -> np.ndarray:
        c = self.ctrl
        rpy = quat_to_rpy(c.sim.qpos[:, 3:7])
        parts = common_observation(c, rpy, "phase_sin_cos" in self.obs_layout.slices())
        robot_xy, load = c.sim.qpos[:, :2], self._observed_load()
        parts += [np.stack([robot_xy[:, 0], robot_xy[:, 1], np.sin(rpy[:, 2]), np.cos(rpy[:, 2])], axis=1),
                  load, self.goal]
        if self.task.robot_frame_obs:
            parts += [rotate_yaw(load - robot_xy, rpy[:, 2]), rotate_yaw(self.goal - load, rpy[:, 2])]
        if self.task.load_history_steps:
            fresh = self.load_history_fresh
            self.load_history[fresh] = load[fresh, None]
            fresh[:] = False
            moved = self.load_history - load[:, None]  # (N, H, 2): where it was seen, from where it is seen now
            parts.append(np.concatenate([rotate_yaw(moved[:, i], rpy[:, 2]) for i in range(moved.shape[1])], axis=1))
            self._observed_load_now = load
        return np.concatenate(parts, axis=1).astype(np.float32)

    def _remember_observed_load(self) -> None:
        """The load of the observation step() returns becomes the newest of the history."""
        if self.task.load_history_steps:
            self.load_history = np.concatenate([self._observed_load_now[:, None], self.load_history[:, :-1]], axis=1)

    # ------------------------------------------------------------------ step

    def _after_ctrl_step(self, live: np.ndarray) -> None:
        if self.recorder is not None:
            self.recorder.record(self.ctrl.sim.qpos, live)
        self.elapsed_s += self.dt_ctrl
        self.attempt.track(live, self.load_xy(), self.goal, self.load_speed(), self.elapsed_s)

    def step(self, action: np.ndarray):
        """One planner step = controller steps until the next swing starts (at most T_sw + one step)."""
        pairs, cmd = self.action_to_goal(action)
        fell = run_swing_phase(self.ctrl, self.policy, pairs, cmd, self.max_ctrl_steps, self._after_ctrl_step)
        self.load_noise.advance()
        self.steps += 1
        dist = self.load_goal_dist()
        ended_at_rest = ~fell & self.end_at_rest & self.attempt.entered & self.attempt.at_rest(self.rest_s)
        robot_load = self.robot_load_dist()
        state = terms.NavLoadState(load_goal_dist=dist, prev_load_goal_dist=self.prev_dist,
                                   robot_load_dist=robot_load, prev_robot_load_dist=self.prev_robot_load_dist,
                                   ended_at_rest=ended_at_rest)
        reward = np.zeros(self.num_envs)
        parts = {}
        for name, term in self.task.rewards.items():
            parts[name] = term.weight * terms.REWARD_TERMS[name](state, **term.params)
            reward += parts[name]
        reward[fell] = 0.0  # the controller reset these envs mid-step: the distances jumped
        success = terms.success(dist, self.success_radius)
        terminated = fell | ended_at_rest
        truncated = ~terminated & ((self.steps >= self.max_planner_steps) | (success & self.task.end_on_success))
        self.prev_dist = dist.copy()  # _start() rewrites prev_dist of reset envs in place
        self.prev_robot_load_dist = robot_load.copy()
        info = {"success": success, "fell": fell, "elapsed_s": self.elapsed_s.copy(), "reward_terms": parts,
                "load_goal_dist": dist, **self.attempt.info(self.rest_s)}
        done = terminated | truncated
        final_obs = self.observe()
        info["final_obs"] = final_obs
        if done.any():
            ids = np.nonzero(done)[0]
            info["episode_ids"] = self.episode_ids[ids].copy()
            self.ctrl.reset_envs(ids[~fell[ids]])  # fallen envs were already reset by the controller
            self._start(ids)
        obs = self.observe() if done.any() else final_obs
        self._remember_observed_load()
        return obs, reward, terminated, truncated, info


def make_navload_env(spec: JobSpec, controller: tuple[ControllerPolicy, JobSpec], domain: NavLoadDomain,
                     task: NavLoadTask, observation: ObservationSpec, num_envs: int,
                     randomization: RandomizationSpec | None = None, sim_threads: int | None = None,
                     **options) -> NavLoadEnv:
    """The one NavLoad env factory: the planner job `spec`'s robot and gait over a frozen controller (its policy
    and job spec), in `domain` (randomization: the training sim's dynamics randomization; None = the domain's
    fixed physics). Plain, picklable arguments: a SubprocEnv child builds its env with it. `options`: the
    evaluation protocol's (fixed episodes, attempts that end at the goal, their timeout and radius)."""
    if sim_threads is not None:
        domain = dataclasses.replace(domain, sim=domain.sim.model_copy(update={"threads": sim_threads}))
    policy, controller_spec = controller
    return NavLoadEnv(robot=spec.robot, gait=spec.gait, residual=spec.residual, task=task, observation=observation,
                      controller=controller_spec, controller_policy=policy, domain=domain,
                      randomization=randomization, seed=spec.seed, num_envs=num_envs, **options)
