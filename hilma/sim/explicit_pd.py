"""Joint PD computed every physics step in Python, with motor torque-speed limits and action latency.

The training sim runs PD inside MuJoCo's position actuators (cheap, 200 Hz). The gazebo-like domain
instead uses torque motors and this PD at the physics rate (1 kHz), so the same targets meet a
different actuator: a torque that falls with joint speed, and targets that arrive late.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np

from hilma.sim.batch import FULL, BatchedSim
from hilma.storage import array_state, state_array


class ExplicitPDSim(BatchedSim):
    """A BatchedSim over a model with motor actuators; `step(targets, nsub)` takes joint targets."""

    def __init__(self, models, num_envs=None, threads=2, seed=0, *, kp: np.ndarray, kd: np.ndarray,
                 torque_limit: np.ndarray, zero_torque_speed: np.ndarray | None, latency_steps: int = 0,
                 joint_qpos: np.ndarray, joint_dof: np.ndarray, warmstart: str = "cold", **kw):
        self.prev_targets: np.ndarray | None = None  # set before BatchedSim's constructor calls reset()
        self._env_data: list[mujoco.MjData] | None = None
        self._executor: ThreadPoolExecutor | None = None  # the carried warmstart's worker threads, made when needed
        super().__init__(models, num_envs, threads, seed, **kw)
        if warmstart not in ("cold", "carried"):
            raise ValueError(f"warmstart must be 'cold' or 'carried', got {warmstart!r}")
        if warmstart == "carried":  # each env's own MjData keeps its qacc_warmstart from step to step
            self._env_data = [mujoco.MjData(m) for m in self.models]
        n, nu = self.num_envs, self.nu
        self.kp_nominal = np.broadcast_to(np.asarray(kp, float), (nu,)).copy()
        self.kd_nominal = np.broadcast_to(np.asarray(kd, float), (nu,)).copy()
        self.kp = np.tile(self.kp_nominal, (n, 1))
        self.kd = np.tile(self.kd_nominal, (n, 1))
        self.torque_limit = np.asarray(torque_limit, float)
        self.zero_torque_speed = None if zero_torque_speed is None else np.asarray(zero_torque_speed, float)
        self.set_latency(None, int(latency_steps))
        self.joint_qpos = np.asarray(joint_qpos) + 1  # +1: state rows start with time
        self.joint_dof = np.asarray(joint_dof) + 1 + self.nq
        self.torque = np.zeros((n, nu))

    def available_torque(self, dq: np.ndarray) -> np.ndarray:
        """Torque-speed curve: full torque at rest, falling linearly to zero at the no-load speed."""
        if self.zero_torque_speed is None:
            return np.broadcast_to(self.torque_limit, dq.shape)
        return self.torque_limit * np.clip(1.0 - np.abs(dq) / self.zero_torque_speed, 0.0, 1.0)

    def step(self, ctrl: np.ndarray, nsub: int = 1) -> np.ndarray:
        targets = np.asarray(ctrl, dtype=np.float64)
        if self.prev_targets is None:  # the first step after construction has nothing older to apply
            self.prev_targets = targets.copy()
        nsub = int(nsub)
        latency = self._latency_within(nsub) if self._has_latency else None
        bad = np.zeros(self.num_envs, dtype=bool)
        cbuf, sbuf, dbuf = self._buffers_for(1)
        for k in range(nsub):
            # the previous targets still act during each env's latency
            target = targets if latency is None else np.where((k < latency)[:, None], self.prev_targets, targets)
            q = self._state[:, self.joint_qpos]
            dq = self._state[:, self.joint_dof]
            limit = self.available_torque(dq)
            self.torque = np.clip(self.kp * (target - q) - self.kd * dq, -limit, limit)
            self._ctrl[:] = self.torque
            if self._env_data is not None:
                bad |= self._advance_carried(self.torque)
                continue
            cbuf[:, 0] = self.torque
            bad |= self._advance(cbuf, sbuf, dbuf)
        self.prev_targets = targets.copy()
        self.bad = bad
        return bad

    def _advance_carried(self, torque: np.ndarray) -> np.ndarray:
        """One physics step of every env with mj_step on its own MjData: the solver starts from the
        acceleration of that env's previous step, as in plain MuJoCo. Same outputs as `_advance`. The envs are
        split over `threads` worker threads (mj_step releases the GIL; each env's MjData and state row belong to
        one thread), so the result does not depend on the thread count."""
        was_bad = self._bad_rows(self._state)
        self._sensordata[was_bad] = np.nan  # not simulated until reset, as in `_advance`
        xfrc = self.substep_forces()  # None without a substep force (each MjData's xfrc_applied stays zero)
        rows = np.flatnonzero(~(was_bad | self.held))
        chunks = [c for c in np.array_split(rows, min(self.threads, rows.size)) if c.size] if rows.size else []
        if len(chunks) > 1:
            for f in [self._pool().submit(self._step_rows, c, torque, xfrc) for c in chunks]:
                f.result()
        elif chunks:
            self._step_rows(chunks[0], torque, xfrc)
        self.bad = was_bad | self._bad_rows(self._state)
        return self.bad

    def _step_rows(self, rows: np.ndarray, torque: np.ndarray, xfrc: np.ndarray | None) -> None:
        for i in rows:
            d, m = self._env_data[i], self.models[i]
            mujoco.mj_setState(m, d, self._state[i], FULL)  # FULLPHYSICS leaves qacc_warmstart as it was
            d.ctrl[:] = torque[i]
            if xfrc is not None:
                d.xfrc_applied[:] = xfrc[i]
            mujoco.mj_step(m, d)
            mujoco.mj_getState(m, d, self._state[i], FULL)
            self._sensordata[i] = d.sensordata

    def close(self) -> None:
        super().close()
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def _pool(self) -> ThreadPoolExecutor:
        if self._executor is None:
            self._executor = ThreadPoolExecutor(self.threads, thread_name_prefix="explicit-pd")
        return self._executor

    @property
    def step_controls(self) -> np.ndarray:
        # The torques change at every physics step, one base step() each: the controls of a whole step()
        # are not kept, and the base class's figure would hold only the last physics step's.
        raise NotImplementedError("ExplicitPDSim does not keep the torques of a whole step()")

    def reset(self, env_ids, qpos, qvel=None, ctrl=None) -> None:
        # ctrl given by callers is a joint target; the motors' ctrl is a torque: start at zero.
        super().reset(env_ids, qpos, qvel, None if ctrl is None else np.zeros_like(np.atleast_2d(ctrl)))
        if self._env_data is not None:  # a new episode's solver starts cold, as after mj_resetData
            for i in (range(self.num_envs) if env_ids is None else np.atleast_1d(env_ids)):
                self._env_data[int(i)].qacc_warmstart[:] = 0.0
        if self.prev_targets is not None and ctrl is not None:
            ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids)
            self.prev_targets[ids] = ctrl

    def state_dict(self) -> dict:
        """BatchedSim's, plus the targets a latency still applies and the per-env PD gains."""
        state = {**super().state_dict(), "prev_targets": array_state(self.prev_targets), "kp": array_state(self.kp),
                 "kd": array_state(self.kd), "torque": array_state(self.torque)}
        if self._env_data is not None:  # a carried warmstart is state: the next step starts from it
            state["qacc_warmstart"] = array_state(np.stack([d.qacc_warmstart.copy() for d in self._env_data]))
        return state

    def load_state_dict(self, state: dict) -> None:
        if "kp" not in state:
            raise ValueError("the sim state is not an explicit-PD sim's")
        kp, kd, torque = (state_array(state[k]) for k in ("kp", "kd", "torque"))
        if kp.shape != self.kp.shape or kd.shape != self.kd.shape or torque.shape != self.torque.shape:
            raise ValueError(f"explicit PD state of gains {tuple(kp.shape)}, this sim has {self.kp.shape}")
        super().load_state_dict(state)
        self.prev_targets = state_array(state["prev_targets"])
        self.kp, self.kd, self.torque = kp, kd, torque
        if self._env_data is not None:
            warm = state_array(state["qacc_warmstart"]) if "qacc_warmstart" in state else None
            for i, d in enumerate(self._env_data):
                d.qacc_warmstart[:] = 0.0 if warm is None else warm[i]

    def set_model_params(self, env_ids, kp_scale=None, kd_scale=None, friction_scale=None,
                         base_mass_add_kg=None) -> None:
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids)
        if kp_scale is not None:
            self.kp[ids] = self.kp_nominal * np.asarray(kp_scale, float).reshape(-1, 1)
        if kd_scale is not None:
            self.kd[ids] = self.kd_nominal * np.asarray(kd_scale, float).reshape(-1, 1)
        if friction_scale is not None or base_mass_add_kg is not None:
            super().set_model_params(ids, friction_scale=friction_scale, base_mass_add_kg=base_mass_add_kg)


def motor_model_check(model: mujoco.MjModel) -> None:
    """Explicit PD needs torque motors (gain fixed, no bias)."""
    if np.any(model.actuator_biastype != mujoco.mjtBias.mjBIAS_NONE):
        raise ValueError("ExplicitPDSim needs a scene built with actuation='motor'")
