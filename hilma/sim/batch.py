"""N MuJoCo envs stepped together by mujoco.rollout's native thread pool, with per-env models for randomisation."""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from hilma.storage import array_state, rng_state, set_rng_state, state_array

FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel, act, history, plugin state
CTRL = mujoco.mjtState.mjSTATE_CTRL.value
XFRC = mujoco.mjtState.mjSTATE_XFRC_APPLIED.value
# (qvel (N, nv), xfrc (N, nbody, 6)) -> None: writes the xfrc_applied of the next physics step (see set_substep_force)
SubstepForce = Callable[[np.ndarray, np.ndarray], None]
FLOOR_GEOM = "floor"
MAX_QVEL = 1.0e3  # |qvel| above this (rad/s or m/s) = diverged
# The model fields set_model_params writes (mj_setConst derives the rest from them).
MODEL_PARAM_FIELDS = ("actuator_gainprm", "actuator_biasprm", "geom_friction", "body_mass", "body_inertia")


def _as_ids(env_ids, n: int) -> np.ndarray:
    ids = np.arange(n) if env_ids is None else np.atleast_1d(np.asarray(env_ids, dtype=np.int64))
    if ids.size and (ids.min() < -n or ids.max() >= n):
        raise IndexError(f"env ids out of range for {n} envs: {ids}")
    return ids % n


def _per_env(value, k: int, name: str) -> np.ndarray:
    """Scalar, (k,) or (k, m) -> (k, 1) or (k, m) float array."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(k, float(a))
    if a.shape[0] != k:
        raise ValueError(f"{name}: expected {k} values (one per env id), got shape {a.shape}")
    return a.reshape(k, -1)


class BatchedSim:
    """N independent copies of one scene, stepped together.

    Stepping is one call to a persistent `mujoco.rollout.Rollout` (C++ thread pool, GIL released). On
    the 2-core dev machine (MuJoCo 4.0.1, Go1 standing, 2 threads, nsub 4; medians of interleaved runs)
    it gave 99k / 111k / 116k physics steps/s at N = 64 / 128 / 256 against 97k / 103k / 93k for a
    persistent Python thread pool calling mj_step(nstep=nsub) per env (bench.thread_pool_steps_per_s),
    and 66k / 64k / 56k on one thread; a bare rollout reached 104k / 115k / 122k. The whole state
    lives in one (N, nstate) numpy array of MuJoCo's mjSTATE_FULLPHYSICS vectors (time | qpos | qvel |
    act ...), so there is no Python loop per env in step().

    models: one MjModel (copied per env unless per_env_models=False; then it is shared and gets its
    auto-reset disabled in place) or a list of N models of equal sizes. seed seeds `self.rng` for
    callers' random draws; the physics itself is deterministic.

    Thread safety: during step() each worker thread owns one scratch MjData and writes only the rows
    of the output arrays of the envs it was handed; MjModels are only read. set_model_params(),
    reset() and data_at() run on the caller's thread between steps and must not be called from
    another thread while step() runs (BatchedSim is not itself thread-safe; one owner thread).

    Notes:
    - sensordata after step() is what MuJoCo computed inside the last physics step, i.e. at the
      state *before* its integration (one physics step, e.g. 5 ms, older than qpos/qvel), exactly as
      `data.sensordata` after mj_step. reset() refreshes it at the new state with mj_forward.
    - The solver warmstart starts from zero at each step() call (rollout does not return it); over
      4 standing Go1 steps that changed the state by ~4e-16 compared with a warm-started mj_step.
    - MuJoCo's auto-reset on NaN is disabled on the models so that divergence is visible: an env
      that turns non-finite or faster than `max_qvel` is flagged in `bad`; the caller resets it.
      Envs that are already bad when step() starts are not simulated (a safe state is stepped in
      their place and thrown away; their sensordata reads NaN), so MuJoCo does not warn about them
      again; they stay bad until reset().
    """

    def __init__(
        self,
        models: mujoco.MjModel | Sequence[mujoco.MjModel],
        num_envs: int | None = None,
        threads: int = 2,
        seed: int = 0,
        *,
        per_env_models: bool = True,
        base_body: str = "trunk",
        max_qvel: float = MAX_QVEL,
        chunk_size: int | None = None,
    ):
        if isinstance(models, mujoco.MjModel):
            if num_envs is None:
                raise ValueError("num_envs is required when a single model is given")
            base = models
            self.models = [copy.copy(base) for _ in range(num_envs)] if per_env_models else [base] * num_envs
        else:
            self.models = list(models)
            if num_envs is not None and num_envs != len(self.models):
                raise ValueError(f"num_envs={num_envs} but {len(self.models)} models were given")
            per_env_models = len({id(m) for m in self.models}) == len(self.models)
        if not self.models:
            raise ValueError("BatchedSim needs at least one env")
        self.num_envs = n = len(self.models)
        self.per_env_models = per_env_models
        self.threads = max(1, int(threads))
        self.rng = np.random.default_rng(seed)
        self.max_qvel = float(max_qvel)
        self.chunk_size = chunk_size

        m0 = self.models[0]
        self.nq, self.nv, self.nu, self.nsensordata = m0.nq, m0.nv, m0.nu, m0.nsensordata
        self.nstate = mujoco.mj_stateSize(m0, FULL)
        for m in self.models:
            if (m.nq, m.nv, m.nu, m.nsensordata, mujoco.mj_stateSize(m, FULL)) != (
                self.nq, self.nv, self.nu, self.nsensordata, self.nstate,
            ):
                raise ValueError("all models of a BatchedSim must have the same sizes (nq, nv, nu, nsensordata)")
        for m in {id(m): m for m in self.models}.values():
            m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET

        # state layout: [time | qpos | qvel | act | ...]
        self._qpos_sl = slice(1, 1 + self.nq)
        self._qvel_sl = slice(1 + self.nq, 1 + self.nq + self.nv)

        # indices used by randomisation helpers
        self.base_body = mujoco.mj_name2id(m0, mujoco.mjtObj.mjOBJ_BODY, base_body)
        self._root_dof = None
        if self.base_body >= 0:
            j = int(m0.body_jntadr[self.base_body])
            if j >= 0 and m0.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                self._root_dof = int(m0.jnt_dofadr[j])
        self._friction_geoms = self._floor_and_robot_geoms(m0, self.base_body)
        self._pd_actuators = np.flatnonzero(
            (m0.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED) & (m0.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)
        )
        # each env's nominal parameters, which set_model_params scales (per env: models may differ)
        self._nominal = {f: np.stack([getattr(m, f).copy() for m in self.models]) for f in MODEL_PARAM_FIELDS}
        # actuated joint qpos address per actuator (for reset's default ctrl)
        self._act_qpos = np.full(self.nu, -1, dtype=np.int64)
        for a in range(self.nu):
            if m0.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
                self._act_qpos[a] = m0.jnt_qposadr[m0.actuator_trnid[a, 0]]

        # scratch data: one per rollout thread, one for reset/data_at on the caller's thread
        self._rollout = mj_rollout.Rollout(nthread=self.threads if self.threads > 1 else 0)
        self._thread_data = [mujoco.MjData(m0) for _ in range(self.threads)]
        self._scratch = mujoco.MjData(m0)

        # a safe state (home keyframe if the model has one) stands in for non-finite envs
        if m0.nkey > 0:
            mujoco.mj_resetDataKeyframe(m0, self._scratch, 0)
        else:
            mujoco.mj_resetData(m0, self._scratch)
        self._safe_state = np.empty(self.nstate)
        mujoco.mj_getState(m0, self._scratch, self._safe_state, FULL)

        self._state = np.ascontiguousarray(np.tile(self._safe_state, (n, 1)))
        self._sensordata = np.zeros((n, self.nsensordata))
        self._ctrl = np.zeros((n, self.nu))
        self._step_controls = np.zeros((n, 1, self.nu))
        self.nbody = m0.nbody
        self._substep_force: SubstepForce | None = None
        self._ctrl_xfrc: np.ndarray | None = None  # (N, 1, nu + 6 nbody): one physics step's ctrl and xfrc_applied
        self.latency_steps = np.zeros(n, dtype=np.int64)  # per env, see set_latency
        self._has_latency = False
        self._buffers: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.bad = np.zeros(n, dtype=bool)
        self.held = np.zeros(n, dtype=bool)  # see hold()
        self._sensor_slices = {
            m0.sensor(i).name: slice(int(m0.sensor_adr[i]), int(m0.sensor_adr[i] + m0.sensor_dim[i]))
            for i in range(m0.nsensor)
        }
        self.reset(None, self._state[:, self._qpos_sl].copy())

    # ------------------------------------------------------------------ state views
    @property
    def qpos(self) -> np.ndarray:
        """(N, nq) view into the batch state; write through reset() (direct writes skip mj_forward)."""
        return self._state[:, self._qpos_sl]

    @property
    def qvel(self) -> np.ndarray:
        """(N, nv) view into the batch state."""
        return self._state[:, self._qvel_sl]

    @property
    def time(self) -> np.ndarray:
        """(N,) simulated seconds since each env's last reset."""
        return self._state[:, 0]

    @property
    def sensordata(self) -> np.ndarray:
        """(N, nsensordata), see the class notes for its timing."""
        return self._sensordata

    @property
    def ctrl(self) -> np.ndarray:
        """(N, nu) the controls the last step() was given (PD position targets for hilma scenes); with latency,
        step_controls holds what was applied."""
        return self._ctrl

    @property
    def step_controls(self) -> np.ndarray:
        """(N, nsub, nu) the controls the last step() applied at each physics step (reset() leaves it). The
        array is reused: valid until the next step()."""
        return self._step_controls

    @property
    def state(self) -> np.ndarray:
        """(N, nstate) mjSTATE_FULLPHYSICS rows (time, qpos, qvel, ...), for checkpoints."""
        return self._state

    def sensor(self, name: str) -> np.ndarray:
        """(N, dim) view of one named sensor's columns in sensordata."""
        try:
            return self._sensordata[:, self._sensor_slices[name]]
        except KeyError:
            raise KeyError(f"no sensor named {name!r}; have {sorted(self._sensor_slices)}") from None

    def sensor_columns(self, names) -> np.ndarray:
        """sensordata column indices of the named sensors, concatenated in order (one fancy index per read)."""
        for name in names:
            self.sensor(name)  # a clear KeyError for an unknown name
        return np.concatenate([np.arange(self._sensor_slices[n].start, self._sensor_slices[n].stop) for n in names])

    @property
    def sensor_names(self) -> list[str]:
        return list(self._sensor_slices)

    # ------------------------------------------------------------------ stepping
    def _buffers_for(self, nsub: int):
        buf = self._buffers.get(nsub)
        if buf is None:
            n = self.num_envs
            buf = (np.empty((n, nsub, self.nu)), np.empty((n, nsub, self.nstate)), np.empty((n, nsub, self.nsensordata)))
            self._buffers[nsub] = buf
        return buf

    def set_latency(self, env_ids, steps) -> None:
        """Action latency of env_ids (None = all), in physics steps: step(ctrl, nsub) applies the previous
        step()'s ctrl for the first `steps` of its nsub physics steps (at most nsub: one step() late)."""
        ids = _as_ids(env_ids, self.num_envs)
        steps = np.broadcast_to(np.asarray(steps), ids.shape)
        if (steps < 0).any():
            raise ValueError("latency steps must be >= 0")
        self.latency_steps[ids] = steps
        self._has_latency = bool(self.latency_steps.any())

    def _latency_within(self, nsub: int) -> np.ndarray:
        """latency_steps, checked to be at most one step() of nsub physics steps."""
        if self.latency_steps.max() > nsub:
            raise ValueError(f"latency of {self.latency_steps.max()} physics steps is more than one step() of {nsub}")
        return self.latency_steps

    def step(self, ctrl: np.ndarray, nsub: int = 1) -> np.ndarray:
        """Advance every env nsub physics steps with ctrl (N, nu) held (after its latency, if any);
        returns `bad` (N,) bool."""
        ctrl = np.asarray(ctrl, dtype=np.float64)
        if ctrl.shape != (self.num_envs, self.nu):
            raise ValueError(f"ctrl must have shape ({self.num_envs}, {self.nu}), got {ctrl.shape}")
        nsub = int(nsub)
        if nsub < 1:
            raise ValueError("nsub must be >= 1")
        cbuf, sbuf, dbuf = self._buffers_for(nsub)
        cbuf[:] = ctrl[:, None, :]
        if self._has_latency:
            latency = self._latency_within(nsub)
            late = np.arange(nsub)[None, :] < latency[:, None]  # (N, nsub): the previous ctrl still acts
            cbuf[late] = np.broadcast_to(self._ctrl[:, None, :], cbuf.shape)[late]
        self._ctrl[:] = ctrl
        if self._substep_force is None:
            return self._advance(cbuf, sbuf, dbuf)
        # The force depends on the state each physics step starts from: one rollout call per physics step.
        _, sbuf1, dbuf1 = self._buffers_for(1)
        for k in range(nsub):
            self._advance(cbuf[:, k:k + 1], sbuf1, dbuf1)
        self._step_controls = cbuf
        return self.bad

    # ------------------------------------------------------------------ external forces
    def set_substep_force(self, force: SubstepForce | None) -> None:
        """A force applied at every physics step: before each one, `force(qvel, xfrc)` writes into `xfrc`
        (N, nbody, 6; zeroed first) the xfrc_applied of every env (world-frame force, then torque, at each body's
        centre of mass) from the velocities (N, nv) that step starts from. step() then makes one rollout call
        per physics step instead of one per step(). None: no external force."""
        self._substep_force = force
        self._ctrl_xfrc = None if force is None else np.zeros((self.num_envs, 1, self.nu + 6 * self.nbody))

    def substep_forces(self) -> np.ndarray | None:
        """(N, nbody, 6) the xfrc_applied the next physics step applies (None without a substep force)."""
        if self._substep_force is None:
            return None
        xfrc = self._ctrl_xfrc[:, 0, self.nu:].reshape(self.num_envs, self.nbody, 6)
        xfrc[...] = 0.0
        self._substep_force(self.qvel, xfrc)
        return xfrc

    def _advance(self, cbuf: np.ndarray, sbuf: np.ndarray, dbuf: np.ndarray) -> np.ndarray:
        """Roll every env through the controls cbuf (N, nsub, nu) into sbuf/dbuf; update state and `bad`.
        With a substep force, cbuf is one physics step and the force joins it as xfrc_applied."""
        nsub = cbuf.shape[1]
        self._step_controls = cbuf
        controls, spec = cbuf, CTRL
        if self._substep_force is not None:
            if nsub != 1:
                raise ValueError("a substep force is applied one physics step at a time")
            self.substep_forces()
            self._ctrl_xfrc[:, :, :self.nu] = cbuf
            controls, spec = self._ctrl_xfrc, CTRL | XFRC
        init = self._state
        was_bad = self._bad_rows(init)
        skip = was_bad | self.held
        if skip.any():
            init = init.copy()
            init[skip] = self._safe_state
        self._rollout.rollout(
            self.models, self._thread_data, init, controls,
            control_spec=spec, skip_checks=True, nstep=nsub,
            initial_warmstart=None, state=sbuf, sensordata=dbuf, chunk_size=self.chunk_size,
        )
        keep = ~skip
        if skip.any():
            self._state[keep] = sbuf[keep, -1]
            self._sensordata[keep] = dbuf[keep, -1]
            self._sensordata[was_bad] = np.nan
        else:
            self._state[:] = sbuf[:, -1]
            self._sensordata[:] = dbuf[:, -1]
        self.bad = was_bad | self._bad_rows(self._state)
        return self.bad

    def hold(self, env_ids, held: bool = True) -> None:
        """Stop (held=True) or resume simulating env_ids (None = all). step() leaves a held env's state and
        sensordata as they are, until it is released; reset() does not release it. An evaluation holds the env of
        an attempt that has ended, so the batch does not simulate it on while the other attempts run (in the
        explicit-PD sim, where each env is stepped on its own, that is time saved)."""
        self.held[_as_ids(env_ids, self.num_envs)] = bool(held)

    def _bad_rows(self, state: np.ndarray) -> np.ndarray:
        """(n,) rows of a state array that are non-finite or move faster than max_qvel."""
        # Fast path, two reductions: a finite sum means every entry is finite (NaN and inf propagate), and
        # the max speed is then a number. Only a batch that fails it is checked row by row.
        if np.isfinite(state.sum()) and np.abs(state[:, self._qvel_sl]).max(initial=0.0) <= self.max_qvel:
            return np.zeros(state.shape[0], dtype=bool)
        with np.errstate(invalid="ignore"):
            fast = (np.abs(state[:, self._qvel_sl]) > self.max_qvel).any(axis=1)
        return fast | ~np.isfinite(state).all(axis=1)

    # ------------------------------------------------------------------ reset
    def reset(self, env_ids, qpos: np.ndarray, qvel: np.ndarray | None = None, ctrl: np.ndarray | None = None) -> None:
        """Set qpos (k, nq) / qvel (k, nv, default 0) of env_ids (None = all), time 0, and run mj_forward.

        ctrl (k, nu) only matters for the touch sensors of the refreshed sensordata; by default it is
        each actuated joint's new position (PD exerts no position force).
        """
        ids = _as_ids(env_ids, self.num_envs)
        k = ids.size
        if k == 0:
            return
        qpos = np.broadcast_to(np.asarray(qpos, dtype=np.float64), (k, self.nq))
        qvel = np.zeros((k, self.nv)) if qvel is None else np.broadcast_to(np.asarray(qvel, np.float64), (k, self.nv))
        if ctrl is None:
            ctrl = np.zeros((k, self.nu))
            has = self._act_qpos >= 0
            ctrl[:, has] = qpos[:, self._act_qpos[has]]
        ctrl = np.broadcast_to(np.asarray(ctrl, dtype=np.float64), (k, self.nu))
        rows = self._state[ids]
        rows[:] = self._safe_state
        rows[:, 0] = 0.0
        rows[:, self._qpos_sl] = qpos
        rows[:, self._qvel_sl] = qvel
        self._state[ids] = rows
        self._ctrl[ids] = ctrl
        d = self._scratch
        for j, i in enumerate(ids):
            self._load(int(i), d, ctrl[j])
            mujoco.mj_forward(self.models[i], d)
            self._sensordata[i] = d.sensordata
        self.bad[ids] = self._bad_rows(rows)

    def _load(self, i: int, d: mujoco.MjData, ctrl: np.ndarray) -> None:
        mujoco.mj_resetData(self.models[i], d)
        mujoco.mj_setState(self.models[i], d, self._state[i], FULL)
        d.ctrl[:] = ctrl

    def data_at(self, env_id: int) -> mujoco.MjData:
        """A scratch MjData holding env_id's current state after mj_forward (contacts, xpos, ...).

        The same object is reused by the next data_at()/reset() call: copy what you keep.
        """
        i = int(env_id) % self.num_envs
        self._load(i, self._scratch, self._ctrl[i])
        mujoco.mj_forward(self.models[i], self._scratch)
        return self._scratch

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        """Everything that decides the envs' future, as tensors: the physics state rows, sensordata (computed
        inside the last physics step, not recomputable from the state), the last ctrl (what a latency still
        applies), the bad and held flags, latencies, `rng`, and each env's randomized model parameters. (The solver
        warmstart is not state: each step() starts it from zero.)"""
        state = {"num_envs": self.num_envs, "nstate": self.nstate, "state": array_state(self._state),
                 "sensordata": array_state(self._sensordata), "ctrl": array_state(self._ctrl),
                 "bad": array_state(self.bad), "held": array_state(self.held),
                 "latency_steps": array_state(self.latency_steps), "rng": rng_state(self.rng)}
        if self.per_env_models:
            state["models"] = {f: array_state(np.stack([getattr(m, f) for m in self.models]))
                               for f in MODEL_PARAM_FIELDS}
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore a state_dict() of a BatchedSim of the same scene and size (ValueError otherwise)."""
        if (int(state["num_envs"]), int(state["nstate"])) != (self.num_envs, self.nstate):
            raise ValueError(f"a sim state of {int(state['num_envs'])} envs x {int(state['nstate'])} state numbers "
                             f"does not fit this sim of {self.num_envs} envs x {self.nstate}")
        models = state.get("models")
        if models is not None and not self.per_env_models:
            raise ValueError("the sim state holds per-env models, this sim shares one model")
        arrays = {k: state_array(state[k]) for k in ("state", "sensordata", "ctrl", "bad", "latency_steps")}
        for name, mine in (("state", self._state), ("sensordata", self._sensordata), ("ctrl", self._ctrl),
                           ("bad", self.bad), ("latency_steps", self.latency_steps)):
            if arrays[name].shape != mine.shape:
                raise ValueError(f"sim state {name!r}: shape {arrays[name].shape}, this sim has {mine.shape}")
        if models is not None:
            params = {f: state_array(models[f]) for f in MODEL_PARAM_FIELDS}
            for f in MODEL_PARAM_FIELDS:
                if params[f].shape != self._nominal[f].shape:
                    raise ValueError(f"sim state model field {f!r}: shape {params[f].shape}, this sim has "
                                     f"{self._nominal[f].shape}")
            for i, m in enumerate(self.models):
                # as set_model_params: mj_setConst derives the mass-dependent constants when the mass changed
                mass_changed = not (np.array_equal(m.body_mass, params["body_mass"][i])
                                    and np.array_equal(m.body_inertia, params["body_inertia"][i]))
                for f in MODEL_PARAM_FIELDS:
                    getattr(m, f)[...] = params[f][i]
                if mass_changed:
                    mujoco.mj_setConst(m, self._scratch)
        self._state[...] = arrays["state"]
        self._sensordata[...] = arrays["sensordata"]
        self._ctrl[...] = arrays["ctrl"]
        self.bad = arrays["bad"]
        # a checkpoint written before hold() existed holds no env
        self.held = state_array(state["held"]).astype(bool) if "held" in state else np.zeros(self.num_envs, bool)
        self.set_latency(None, arrays["latency_steps"])
        set_rng_state(self.rng, state["rng"])

    # ------------------------------------------------------------------ randomisation
    @staticmethod
    def _floor_and_robot_geoms(m: mujoco.MjModel, base: int) -> np.ndarray:
        floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        out = [floor] if floor >= 0 else []
        if base >= 0:
            for g in range(m.ngeom):
                b = int(m.geom_bodyid[g])
                while b > 0 and b != base:
                    b = int(m.body_parentid[b])
                if b == base:
                    out.append(g)
        return np.asarray(sorted(set(out)), dtype=np.int64)

    def set_model_params(
        self,
        env_ids,
        kp_scale=None,
        kd_scale=None,
        friction_scale=None,
        base_mass_add_kg=None,
    ) -> None:
        """Per-env dynamics, relative to the nominal model (calls do not compound).

        kp_scale / kd_scale: factor on the PD (position) actuators' kp / kv, scalar, (k,) or (k, nu).
        friction_scale: factor on the sliding friction of the floor and robot geoms (a contact uses the
        max of its pair, so this scales foot-floor friction). base_mass_add_kg: added to the base body
        (its inertia scaled in proportion); mj_setConst then refreshes the derived constants.
        Nominal = each env's model as BatchedSim received it. Needs per-env models (the default); a None
        argument leaves that parameter as it is.
        """
        if not self.per_env_models:
            raise RuntimeError("set_model_params needs per-env models (BatchedSim(per_env_models=True))")
        ids = _as_ids(env_ids, self.num_envs)
        k = ids.size
        nom = self._nominal
        acts = self._pd_actuators
        kp = None if kp_scale is None else _per_env(kp_scale, k, "kp_scale")
        kd = None if kd_scale is None else _per_env(kd_scale, k, "kd_scale")
        fr = None if friction_scale is None else _per_env(friction_scale, k, "friction_scale")
        dm = None if base_mass_add_kg is None else _per_env(base_mass_add_kg, k, "base_mass_add_kg")[:, 0]
        if dm is not None and self.base_body < 0:
            raise ValueError("base_mass_add_kg: the model has no base body of that name")
        if dm is not None:
            light = nom["body_mass"][ids, self.base_body] + dm <= 0
            if light.any():
                raise ValueError(f"base_mass_add_kg {dm[light]} would leave the base with mass <= 0")
        if fr is not None and self.models[0].npair and np.any(fr != 1.0):
            # [choice] refuse rather than guess: an explicit pair (SceneObject.floor_friction) sets its own friction,
            # and scaling it with the floor is a decision no spec makes yet.
            raise ValueError("friction_scale: the model has explicit contact pairs, whose friction it would not scale")
        for j, i in enumerate(ids):
            m = self.models[i]
            if kp is not None:
                m.actuator_gainprm[acts, 0] = nom["actuator_gainprm"][i, acts, 0] * kp[j]
                m.actuator_biasprm[acts, 1] = nom["actuator_biasprm"][i, acts, 1] * kp[j]
            if kd is not None:
                m.actuator_biasprm[acts, 2] = nom["actuator_biasprm"][i, acts, 2] * kd[j]
            if fr is not None:
                g = self._friction_geoms
                m.geom_friction[g, 0] = nom["geom_friction"][i, g, 0] * fr[j, 0]
            if dm is not None:
                b = self.base_body
                m_nom = nom["body_mass"][i, b]
                m.body_mass[b] = m_nom + dm[j]
                m.body_inertia[b] = nom["body_inertia"][i, b] * ((m_nom + dm[j]) / m_nom)
                mujoco.mj_setConst(m, self._scratch)

    def apply_base_velocity_kick(self, env_ids, dv: np.ndarray) -> None:
        """Add dv (k, 3) m/s, world frame, to the base's linear velocity (a push)."""
        if self._root_dof is None:
            raise ValueError("the model has no free-floating base body of that name")
        ids = _as_ids(env_ids, self.num_envs)
        self.add_qvel_columns(ids, self._root_dof, np.broadcast_to(np.asarray(dv, dtype=np.float64), (ids.size, 3)))

    def set_body_mass(self, env_ids, body: int, mass_kg) -> None:
        """Set the mass of `body` in env_ids' models (scalar or (k,)), its inertia scaled with it from the nominal
        (same shape, uniform density); mj_setConst then refreshes the derived constants. Needs per-env models."""
        if not self.per_env_models:
            raise RuntimeError("set_body_mass needs per-env models (BatchedSim(per_env_models=True))")
        ids = _as_ids(env_ids, self.num_envs)
        mass = _per_env(mass_kg, ids.size, "mass_kg")[:, 0]
        if (mass <= 0).any():
            raise ValueError(f"body masses must be > 0, got {mass[mass <= 0]}")
        nom = self._nominal
        for j, i in enumerate(ids):
            m = self.models[i]
            m.body_mass[body] = mass[j]
            m.body_inertia[body] = nom["body_inertia"][i, body] * (mass[j] / nom["body_mass"][i, body])
            mujoco.mj_setConst(m, self._scratch)

    def set_qpos_columns(self, env_ids, start: int, values: np.ndarray) -> None:
        """Overwrite qpos[start:start + m] of env_ids with values (k, m) between steps (a body placed anew: the
        next step starts from it; sensordata keeps its last values until then)."""
        ids = _as_ids(env_ids, self.num_envs)
        values = np.asarray(values, dtype=np.float64).reshape(ids.size, -1)
        cols = 1 + start + np.arange(values.shape[1])
        self._state[np.ix_(ids, cols)] = values

    def add_qvel_columns(self, env_ids, start: int, dv: np.ndarray) -> None:
        """Add dv (k, m) to qvel[start:start + m] of env_ids between steps (a kick)."""
        ids = _as_ids(env_ids, self.num_envs)
        dv = np.asarray(dv, dtype=np.float64).reshape(ids.size, -1)
        cols = 1 + self.nq + start + np.arange(dv.shape[1])
        self._state[np.ix_(ids, cols)] += dv

    def close(self) -> None:
        """Stop the rollout thread pool."""
        if self._rollout is not None and self._rollout.rollout_ is not None:
            self._rollout.close()
        self._rollout = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
