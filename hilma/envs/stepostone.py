"""The StepOStone planner env: a planner sets Bezier points (and, unless the task sets it, the CPG command) once per
swing phase; a frozen controller walks a course of stones straight ahead without touching them. An rsl-rl VecEnv
(PPO steps the whole batch at once) whose observation is the state ("policy"), the depth image ("depth",
(N, 1, H, W)) and the critic's privileged blocks ("privileged")."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np
import torch

from hilma.compile import spaces
from hilma.envs import stepostone_terms as terms
from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.envs.frames import quat_to_rpy, wrap_angle
from hilma.envs.recording import AttemptRecorder
from hilma.envs.planner_step import GoalMap, PPOPlannerEnv, common_observation, run_swing_phase
from hilma.envs.stepostone_course import (Stones, add_stones, draw_course, far_faces, knock_down, nearest_stone,
                                          passed_now, place_stones, stone_contact, stone_contact_sensors, stone_geoms,
                                          stones_in_contact)
from hilma.envs.streams import PerEnvStreams
from hilma.learn.controller_policy import ControllerPolicy
from hilma.sim.depth import DepthCamera
from hilma.spec.experiment import PLANNER_RANDOMIZATION, TRAIN_DOMAIN
from hilma.spec.gait import GaitSpec
from hilma.spec.job import JobSpec
from hilma.spec.observation import ObservationSpec
from hilma.spec.randomization import RandomizationSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sensors import DepthCameraSpec
from hilma.spec.sim import SimSpec
from hilma.spec.suite import StepOStoneSuite
from hilma.spec.tasks.stepostone import CRITIC_STONES, StepOStoneTask
from hilma.storage import array_state, rng_state, set_rng_state, state_array

# [choice] Every course starts at the world origin and runs along +x with the robot facing it: the floor is flat,
# so the course's direction in the world changes nothing, and "along the course" is then plain x.
COURSE_START = np.zeros(2)
COURSE_HEADING = 0.0
DEPTH_STREAM = 7924  # protocol envs: env i's camera noise is seeded by (seed, this, i)


@dataclass(frozen=True)
class StepOStoneDomain:
    """Where the planner walks: the training sim (an exact depth image), or a suite's gazebo-like physics with a
    real depth camera's noise and missing pixels."""

    name: str
    sim: SimSpec
    explicit_pd: bool = False
    zero_torque_speed_rad_s: tuple[float, ...] | None = None
    stall_torque_scale: float = 1.0
    latency_s: float = 0.0
    depth_noise_std_m: float = 0.0
    depth_missing_prob: float = 0.0

    @classmethod
    def training(cls, sim: SimSpec) -> "StepOStoneDomain":
        return cls(TRAIN_DOMAIN, sim)

    @classmethod
    def of_suite(cls, suite: StepOStoneSuite, spec: JobSpec) -> "StepOStoneDomain":
        """A suite's domain: the planner job `spec`'s training sim (suite.physics None), or the suite's physics."""
        p = suite.physics
        if p is None:
            return cls.training(spec.sim)
        return cls(p.name, p.sim, explicit_pd=p.explicit_pd, zero_torque_speed_rad_s=p.zero_torque_speed(),
                   stall_torque_scale=p.motor.stall_torque_scale, latency_s=p.action_latency_s,
                   depth_noise_std_m=p.depth_noise_std_m, depth_missing_prob=p.depth_missing_prob)

    def camera(self, spec: DepthCameraSpec) -> DepthCameraSpec:
        """The planner's camera as this domain reads it (its noise and missing pixels where it has any)."""
        if self.depth_noise_std_m == 0 and self.depth_missing_prob == 0:
            return spec
        return spec.model_copy(update={"noise_std_m": self.depth_noise_std_m, "missing_prob": self.depth_missing_prob})


class StepOStoneEnv(PPOPlannerEnv):
    """Batched StepOStone planner env. Actions in [-1, 1]^17 map linearly onto the residual and command ranges; the
    task then sets the forward speed (forward_speed_fixed) and the lateral speed and yaw rate (course_steering).

    Each episode draws a course (draw_course) into its env's own MjModel: at random in training, or from the
    fixed `course_seeds` of an evaluation protocol (one per trial, in order). `count_stones`: which stones each
    episode hit (data.contact when the stone sensors fire), when (`hit_at_s`, for the video; not in checkpoints)
    and passed, for Table II's counts; the reward needs only the sensors, so training attributes hits to stones
    only to knock them down (knock_down_hit_stones)."""

    device = "cpu"  # rsl-rl reads env.device; the env is numpy on the CPU

    def __init__(self, *, robot: RobotSpec, gait: GaitSpec, residual: ResidualSpec, task: StepOStoneTask,
                 observation: ObservationSpec, controller: JobSpec,
                 controller_policy: Callable[[torch.Tensor], torch.Tensor], domain: StepOStoneDomain,
                 num_envs: int = 1, seed: int = 0, randomization: RandomizationSpec | None = None,
                 episode_length_s: float | None = None, course_seeds: list[int] | None = None,
                 count_stones: bool = False):
        self.task, self.domain, self.observation = task, domain, observation
        self.num_envs = n = num_envs
        self.rng = np.random.default_rng(seed + 7919)
        self.depth_rng = np.random.default_rng(seed + 104729)  # the camera's noise and missing pixels
        # An evaluation protocol's fixed courses (one trial per env): each env's camera noise, and the controller
        # env's draws, from streams of the env's own, so a trial that falls or ends never shifts another's.
        self.depth_streams = PerEnvStreams(seed, DEPTH_STREAM, n) if course_seeds is not None else None
        self.policy = controller_policy
        self.course_seeds, self.count_stones = course_seeds, count_stones
        self.attributes_hits = count_stones or task.knock_down_hit_stones  # which stone each contact is (data.contact)
        self.next_course = 0
        k = task.num_stones
        self.stone_xy = np.zeros((n, k, 2))
        self.stone_yaw = np.zeros((n, k))
        self.stone_half = np.zeros((n, k, 3))
        self.far_face = np.full((n, k), np.inf)  # along the course; inf: parked, never passed
        self.on_course = np.zeros((n, k), dtype=bool)
        self.hit = np.zeros((n, k), dtype=bool)  # touched or stepped on (knocked down), this episode
        self.hit_at_s = np.full((n, k), np.nan)  # the episode time of each stone's first hit (count_stones)
        self.passed = np.zeros((n, k), dtype=bool)  # both hind feet beyond its far face, this episode
        self.course_ids = np.full(n, -1)
        self._ready = False  # the controller env's constructor resets once before this env is set up
        self.ctrl = ControllerEnv(ControllerEnvConfig.for_job(
            controller, n, robot=robot, sim=domain.sim, gait=gait, residual=residual, task=controller.stage.task,
            randomization=randomization or PLANNER_RANDOMIZATION, seed=seed, explicit_pd=domain.explicit_pd,
            zero_torque_speed_rad_s=domain.zero_torque_speed_rad_s, stall_torque_scale=domain.stall_torque_scale,
            latency_s=domain.latency_s, resample_goals=False, shared_clock=True, place_objects=self._place,
            per_env_models=True, per_env_streams=course_seeds is not None,
            edit_scene=lambda spec: add_stones(spec, k, robot)))
        sim = self.ctrl.sim
        feet, robot_sensor = stone_contact_sensors(sim.sensor_names, robot)
        self._foot_cols = sim.sensor_columns(feet)
        self._robot_col = sim.sensor_columns([robot_sensor])[0]
        self.num_feet = len(feet)
        self.hind = np.array([j for j, leg in enumerate(robot.legs) if leg.startswith("R")])
        geoms = stone_geoms(self.ctrl.model)
        self.stone_of_geom = np.full(self.ctrl.model.ngeom, -1)
        self.stone_of_geom[geoms] = np.arange(len(geoms))
        self.camera_spec = domain.camera(observation.depth) if observation.depth is not None else None
        self.cameras = ([DepthCamera(m, self.camera_spec, body=robot.base_body) for m in sim.models]
                        if self.camera_spec is not None else [])
        self._scratch = mujoco.MjData(self.ctrl.model)
        self._depth: np.ndarray | None = None  # this step's images, cast on first read
        self.action_to_goal = GoalMap(self.ctrl.cfg.residual, self.ctrl.cfg.gait)
        self.obs_layout = spaces.planner_obs_layout(task, observation)
        self.critic_layout = spaces.planner_critic_layout(task, observation)
        self.obs_dim, self.act_dim = self.obs_layout.size, spaces.planner_action_layout().size
        self.num_actions = self.act_dim
        self.dt_ctrl = self.ctrl.dt
        self.swing_period = gait.swing_period_s
        self.commanded_m = task.forward_speed_m_s * self.swing_period
        self.max_ctrl_steps = math.ceil(self.swing_period / self.dt_ctrl) + 1
        self.max_episode_length = int(math.ceil((episode_length_s or task.episode_length_s) / self.swing_period))
        self.cfg = {"task": task.model_dump(mode="json"), "domain": domain.name}  # what rsl-rl's logger keeps
        self.steps = np.zeros(n, dtype=np.int64)  # planner steps since each env's episode began
        self._steps_view = torch.from_numpy(self.steps)
        self.elapsed_s = np.zeros(n)
        self.step_touched = np.zeros(n, dtype=bool)  # OR over this planner step's controller steps
        self.step_stepped = np.zeros(n, dtype=bool)
        self.contact_steps = np.zeros(n)  # planner steps with any stone contact, this episode
        self._sums = np.zeros((len(task.rewards), n))
        self.recorder: AttemptRecorder | None = None  # set by an evaluation that makes a video
        self.extras: dict = {}
        self._ready = True
        self.reset()

    # ------------------------------------------------------------------ rsl-rl's VecEnv interface (PPOPlannerEnv)

    def extra_groups(self) -> dict[str, np.ndarray]:
        return {"depth": self.depth_images()} if self.cameras else {}

    # ------------------------------------------------------------------ episodes

    def _draw_course(self) -> Stones:
        if self.course_seeds is not None:
            seed = self.course_seeds[self.next_course % len(self.course_seeds)]
            self.next_course += 1
            return draw_course(np.random.default_rng(seed), self.task, COURSE_START, COURSE_HEADING)
        return draw_course(self.rng, self.task, COURSE_START, COURSE_HEADING)

    def _place(self, ids: np.ndarray, qpos: np.ndarray, rng) -> None:
        """ControllerEnv reset hook (every episode begins here, the controller's own resets after a fall too): the
        robot at the course's start facing along it, and a course of stones in the env's own model."""
        if not self._ready:
            return  # the controller env's first reset, inside its constructor: reset() follows
        for j, i in enumerate(ids):
            stones = self._draw_course()
            if self.course_seeds is not None:
                self.course_ids[i] = (self.next_course - 1) % len(self.course_seeds)
            qpos[j, 0:2] = COURSE_START
            qpos[j, 3:7] = (math.cos(COURSE_HEADING / 2), 0.0, 0.0, math.sin(COURSE_HEADING / 2))
            self._set_course(i, stones)

    def _set_course(self, i: int, stones: Stones) -> None:
        k = len(stones.yaw)
        place_stones(self.ctrl.sim.models[i], stones)
        self.stone_xy[i], self.stone_yaw[i], self.stone_half[i] = 0.0, 0.0, 0.0
        self.stone_xy[i, :k], self.stone_yaw[i, :k], self.stone_half[i, :k] = (stones.centre_xy, stones.yaw,
                                                                              stones.half_size)
        self.far_face[i] = np.inf
        self.far_face[i, :k] = far_faces(stones, COURSE_START, COURSE_HEADING)
        self.on_course[i] = np.arange(self.task.num_stones) < k

    def stones_of(self, i: int) -> Stones:
        k = int(self.on_course[i].sum())
        return Stones(self.stone_xy[i, :k].copy(), self.stone_yaw[i, :k].copy(), self.stone_half[i, :k].copy())

    def reset(self) -> np.ndarray:
        self.ctrl.reset_all()
        self._start(np.arange(self.num_envs))
        return self.observe()

    def _start(self, ids: np.ndarray) -> None:
        self.steps[ids] = 0
        self.elapsed_s[ids] = 0.0
        self.hit[ids] = False
        self.hit_at_s[ids] = np.nan
        self.passed[ids] = False
        self.contact_steps[ids] = 0.0
        self._sums[:, ids] = 0.0
        self._depth = None

    def close(self) -> None:
        self.ctrl.sim.close()

    # ------------------------------------------------------------------ readout

    def along(self) -> np.ndarray:
        """(N,) the base's distance along the course from its start."""
        return self.ctrl.sim.qpos[:, 0] - COURSE_START[0]

    def course_offset(self) -> np.ndarray:
        """(N,) the base's offset across the course's line (left positive), metres."""
        return self.ctrl.sim.qpos[:, 1] - COURSE_START[1]

    def hind_feet_along(self) -> np.ndarray:
        """(N,) the hind foot least far along the course (both hind feet are at least this far)."""
        return self.ctrl.sensordata_feet[:, self.hind, 0].min(axis=1) - COURSE_START[0]

    def steering_command(self) -> np.ndarray:
        """(N, 2) the operator's lateral speed and yaw rate toward the course's line and heading
        (StepOStoneTask.course_steering), within the gait's command ranges."""
        t, c = self.task, self.ctrl
        heading_error = wrap_angle(COURSE_HEADING - quat_to_rpy(c.sim.qpos[:, 3:7])[:, 2])
        steer = np.stack([-t.steering_gain_lateral * self.course_offset(), t.steering_gain_yaw * heading_error], axis=1)
        return np.clip(steer, c.cmd_low[1:], c.cmd_high[1:])

    def observe(self) -> np.ndarray:
        """The planner's state observation, in the order of planner_obs_layout (StepOStoneTask.observation_blocks)."""
        c = self.ctrl
        rpy = quat_to_rpy(c.sim.qpos[:, 3:7])
        rel = COURSE_HEADING - rpy[:, 2]
        parts = common_observation(c, rpy, "phase_sin_cos" in self.obs_layout.slices())
        parts += [np.stack([np.full(self.num_envs, self.task.forward_speed_m_s), np.sin(rel), np.cos(rel)], axis=1),
                  self.course_offset()[:, None], c.lin_vel_yaw[:, :2]]
        return np.concatenate(parts, axis=1).astype(np.float32)

    def depth_images(self) -> np.ndarray:
        """(N, 1, H, W) this planner step's depth images: each env's camera in its own model (its stones) at its
        qpos, kinematics only, on one scratch MjData."""
        if self._depth is None:
            s, d = self.camera_spec, self._scratch
            out = np.zeros((self.num_envs, 1, s.height, s.width), dtype=np.float32)
            qpos = self.ctrl.sim.qpos
            for i, cam in enumerate(self.cameras):
                d.qpos[:] = qpos[i]
                mujoco.mj_kinematics(cam.model, d)
                out[i, 0] = cam.image(d, self.depth_rng if self.depth_streams is None else self.depth_streams.rng(i))
            self._depth = out
        return self._depth

    def critic_observation(self) -> np.ndarray:
        """The critic's privileged blocks, in the order of planner_critic_layout (StepOStoneTask.critic_blocks):
        the next CRITIC_STONES stones not yet passed or knocked down, from the base (along, across, half extent
        along), zeros past the course's end; the base height."""
        n, qpos = self.num_envs, self.ctrl.sim.qpos
        ahead = self.on_course & ~self.passed
        if self.task.knock_down_hit_stones:
            ahead &= ~self.hit
        order = np.argsort(~ahead, axis=1, kind="stable")[:, :CRITIC_STONES]  # courses are drawn in order
        valid = np.take_along_axis(ahead, order, axis=1)
        rows = np.arange(n)[:, None]
        rel = self.stone_xy[rows, order] - qpos[:, None, :2]
        extent = (self.far_face[rows, order] - (self.stone_xy[rows, order, 0] - COURSE_START[0]))
        blocks = np.where(valid[..., None], np.concatenate([rel, np.nan_to_num(extent)[..., None]], axis=2), 0.0)
        return np.concatenate([blocks.reshape(n, -1), qpos[:, 2:3]], axis=1).astype(np.float32)

    # ------------------------------------------------------------------ step

    def _after_ctrl_step(self, live: np.ndarray) -> None:
        sd = self.ctrl.sim.sensordata
        foot = sd[:, self._foot_cols].reshape(self.num_envs, self.num_feet, -1)
        contact = stone_contact(foot[..., 0], foot[..., 1:4], sd[:, self._robot_col])
        touched, stepped = contact.touched & live, contact.stepped & live
        self.step_touched |= touched
        self.step_stepped |= stepped
        self.passed |= live[:, None] & passed_now(self.hind_feet_along(), self.far_face)
        if self.attributes_hits:
            for i in np.nonzero(touched | stepped)[0]:
                found = self._stones_hit(i)
                if self.count_stones:
                    first = found[~self.hit[i, found]]
                    self.hit_at_s[i, first] = self.elapsed_s[i] + self.dt_ctrl  # the end of this controller step
                self.hit[i, found] = True
                if self.task.knock_down_hit_stones:
                    knock_down(self.ctrl.sim.models[i], found)
        self.elapsed_s += self.dt_ctrl
        if self.recorder is not None:
            self.recorder.record(self.ctrl.sim.qpos, live)

    def _stones_hit(self, i: int) -> np.ndarray:
        """The stones env i's robot is in contact with now: from data.contact at its current state, or, where the
        sensors' contact (one physics step older) has just ended, the stone nearest its feet among those still on
        the course (a knocked-down stone is gone)."""
        data = self.ctrl.sim.data_at(i)
        found = stones_in_contact(data, self.stone_of_geom)
        if len(found):
            return found
        stones = self.stones_of(i)
        standing = np.arange(len(stones.yaw))
        if self.task.knock_down_hit_stones:
            standing = standing[~self.hit[i, standing]]
        if not len(standing):
            return standing
        near = nearest_stone(self.ctrl.sensordata_feet[i, :, :2],
                             Stones(stones.centre_xy[standing], stones.yaw[standing], stones.half_size[standing]))
        return standing[near]

    def advance(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """One planner step (the controller over one swing phase): (reward, terminated, truncated, info). Ended
        envs start their next episode; info holds the step's measures from before that."""
        pairs, cmd = self.action_to_goal(action)
        if self.task.forward_speed_fixed:
            cmd[:, 0] = self.task.forward_speed_m_s
        if self.task.course_steering:
            cmd[:, 1:] = self.steering_command()
        self.step_touched[:] = False
        self.step_stepped[:] = False
        start = self.along()
        fell = run_swing_phase(self.ctrl, self.policy, pairs, cmd, self.max_ctrl_steps, self._after_ctrl_step)
        self.steps += 1
        self._depth = None
        along = self.along()
        state = terms.StepOStoneState(touched=self.step_touched.copy(), stepped=self.step_stepped.copy(),
                                      progress_m=np.where(fell, 0.0, along - start), commanded_m=self.commanded_m)
        reward = np.zeros(self.num_envs)
        parts = {}
        for k, (name, term) in enumerate(self.task.rewards.items()):
            parts[name] = term.weight * terms.REWARD_TERMS[name](state, **term.params)
            parts[name][fell] = 0.0  # the controller reset these envs mid-step
            reward += parts[name]
            self._sums[k] += parts[name]
        self.contact_steps += state.touched | state.stepped
        end_of_course = ~fell & (along >= self.task.course_length_m)
        left_course = ~fell & ~end_of_course & (np.abs(self.course_offset()) > self.task.course_half_width_m)
        terminated = fell | end_of_course | left_course
        truncated = ~terminated & (self.steps >= self.max_episode_length)
        done = terminated | truncated
        info = {"fell": fell, "end_of_course": end_of_course, "left_course": left_course, "touched": state.touched,
                "stepped": state.stepped, "along_m": along, "base_xy": self.ctrl.sim.qpos[:, :2].copy(),
                "elapsed_s": self.elapsed_s.copy(), "hit": self.hit.copy(), "hit_at_s": self.hit_at_s.copy(),
                "passed": self.passed.copy(), "course_ids": self.course_ids.copy(), "reward_terms": parts,
                "log": self._episode_log(done, fell, end_of_course, left_course)}
        if done.any():
            ids = np.nonzero(done)[0]
            self.ctrl.reset_envs(ids[~fell[ids]])  # fallen envs were already reset by the controller
            self._start(ids)
        return reward, terminated, truncated, info

    def _episode_log(self, done: np.ndarray, fell: np.ndarray, end_of_course: np.ndarray,
                     left_course: np.ndarray) -> dict:
        """Per-term reward rates (per second) and how the episodes ending now ended (rsl-rl's extras["log"])."""
        ids = np.nonzero(done)[0]
        if not len(ids):
            return {}
        log = self.reward_rates(ids)
        log["Episode_StepOStone/fell"] = torch.tensor(float(fell[ids].mean()))
        log["Episode_StepOStone/end_of_course"] = torch.tensor(float(end_of_course[ids].mean()))
        log["Episode_StepOStone/left_course"] = torch.tensor(float(left_course[ids].mean()))
        log["Episode_StepOStone/stones_passed"] = torch.tensor(float(self.passed[ids].sum(axis=1).mean()))
        if self.attributes_hits:
            log["Episode_StepOStone/stones_hit"] = torch.tensor(float(self.hit[ids].sum(axis=1).mean()))
        log["Episode_StepOStone/contact_step_rate"] = torch.tensor(
            float(np.mean(self.contact_steps[ids] / np.maximum(self.steps[ids], 1))))
        return log

    # ------------------------------------------------------------------ checkpoints

    STATE_ARRAYS = ("elapsed_s", "stone_xy", "stone_yaw", "stone_half", "far_face", "on_course", "hit", "passed",
                    "course_ids", "contact_steps", "_sums")
    IN_PLACE = ("steps",)  # the torch view rsl-rl reads shares it

    def state_dict(self) -> dict:
        """Everything that decides this env's future besides its controller env's (ControllerEnv.state_dict,
        included): counters, each env's course (its stones are written back into its model on load), the
        episode's counts, the next fixed course, both rngs, as tensors."""
        return {"num_envs": self.num_envs, "arrays": {k: array_state(getattr(self, k))
                                                      for k in self.STATE_ARRAYS + self.IN_PLACE},
                "next_course": self.next_course, "rng": rng_state(self.rng), "depth_rng": rng_state(self.depth_rng),
                "controller": self.ctrl.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict() of an env of this config (ValueError, nothing changed, if it does not fit)."""
        if int(state["num_envs"]) != self.num_envs:
            raise ValueError(f"a StepOStone env state of {int(state['num_envs'])} envs does not fit this env of "
                             f"{self.num_envs} envs")
        names = self.STATE_ARRAYS + self.IN_PLACE
        arrays = {k: state_array(state["arrays"][k]) for k in names}
        for k in names:
            if arrays[k].shape != getattr(self, k).shape:
                raise ValueError(f"StepOStone env state {k!r}: shape {arrays[k].shape}, this env has "
                                 f"{getattr(self, k).shape}")
        self.ctrl.load_state_dict(state["controller"])
        for k in self.STATE_ARRAYS:
            setattr(self, k, arrays[k])
        self.steps[...] = arrays["steps"]
        for i in range(self.num_envs):
            stones = self.stones_of(i)
            knocked = self.hit[i, :len(stones.yaw)] if self.task.knock_down_hit_stones else None
            place_stones(self.ctrl.sim.models[i], stones, knocked=knocked)
        self.next_course = int(state["next_course"])
        set_rng_state(self.rng, state["rng"])
        set_rng_state(self.depth_rng, state["depth_rng"])
        self._depth = None


def make_stepostone_env(spec: JobSpec, controller: tuple[ControllerPolicy, JobSpec], domain: StepOStoneDomain,
                        task: StepOStoneTask, observation: ObservationSpec, num_envs: int,
                        randomization: RandomizationSpec | None = None, sim_threads: int | None = None,
                        seed: int | None = None, **options) -> StepOStoneEnv:
    """The one StepOStone env factory: the planner job `spec`'s robot and gait over a frozen controller (its policy
    and job spec), in `domain` (randomization: the training sim's dynamics randomization; None = the domain's fixed
    physics). `options`: episode_length_s, fixed course_seeds and count_stones (the evaluation protocol's)."""
    if sim_threads is not None:
        domain = dataclasses.replace(domain, sim=domain.sim.model_copy(update={"threads": sim_threads}))
    policy, controller_spec = controller
    return StepOStoneEnv(robot=spec.robot, gait=spec.gait, residual=spec.residual, task=task, observation=observation,
                         controller=controller_spec, controller_policy=policy, domain=domain,
                         randomization=randomization, seed=spec.seed if seed is None else seed, num_envs=num_envs,
                         **options)
