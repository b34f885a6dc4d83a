"""Physics throughput probes: raw rollout, a Python thread pool over mj_step, and BatchedSim.step, same model."""

from __future__ import annotations

import copy
import time
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from hilma.sim.batch import CTRL, FULL, BatchedSim


def _standing_start(model: mujoco.MjModel, settle_steps: int = 100) -> tuple[mujoco.MjData, np.ndarray]:
    """A data at the home keyframe (if any) after settle_steps with ctrl = the actuated joints' positions."""
    d = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, d, 0)
    ctrl = np.zeros(model.nu)
    for a in range(model.nu):
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
            ctrl[a] = d.qpos[model.jnt_qposadr[model.actuator_trnid[a, 0]]]
    d.ctrl[:] = ctrl
    mujoco.mj_step(model, d, nstep=settle_steps)
    return d, ctrl


def _timed(fn, steps_per_call: int, seconds: float, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += steps_per_call
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n / dt


def raw_physics_steps_per_s(
    model: mujoco.MjModel, num_envs: int, threads: int = 2, seconds: float = 2.0, nsub: int = 4
) -> float:
    """Physics steps/s of a bare persistent mujoco.rollout over num_envs copies of one state (no bookkeeping
    beyond feeding the last state back in). The ceiling BatchedSim.step can reach."""
    m = copy.copy(model)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    d, ctrl = _standing_start(m)
    nstate = mujoco.mj_stateSize(m, FULL)
    s0 = np.empty(nstate)
    mujoco.mj_getState(m, d, s0, FULL)
    state = np.ascontiguousarray(np.tile(s0, (num_envs, 1)))
    control = np.ascontiguousarray(np.broadcast_to(ctrl, (num_envs, nsub, m.nu)))
    out = np.empty((num_envs, nsub, nstate))
    sens = np.empty((num_envs, nsub, m.nsensordata))
    models = [m] * num_envs
    datas = [mujoco.MjData(m) for _ in range(max(1, threads))]
    with mj_rollout.Rollout(nthread=threads if threads > 1 else 0) as ro:

        def call():
            ro.rollout(models, datas, state, control, control_spec=CTRL, skip_checks=True, nstep=nsub,
                       initial_warmstart=None, state=out, sensordata=sens, chunk_size=None)
            np.copyto(state, out[:, -1])

        return _timed(call, num_envs * nsub, seconds)


def thread_pool_steps_per_s(
    model: mujoco.MjModel, num_envs: int, threads: int = 2, seconds: float = 2.0, nsub: int = 4,
    per_env_models: bool = True,
) -> float:
    """The alternative BatchedSim did not take: one MjData per env, a persistent Python thread pool, each
    worker calling mj_step(nstep=nsub) (GIL released) on its share of envs and copying qpos/qvel/sensordata
    into batch arrays. Kept to re-check the choice on other machines / MuJoCo versions."""
    d0, ctrl = _standing_start(model)
    models = [copy.copy(model) for _ in range(num_envs)] if per_env_models else [model] * num_envs
    datas = [copy.copy(d0) for _ in range(num_envs)]
    qpos = np.empty((num_envs, model.nq))
    qvel = np.empty((num_envs, model.nv))
    sens = np.empty((num_envs, model.nsensordata))
    ctrls = np.tile(ctrl, (num_envs, 1))
    bounds = np.linspace(0, num_envs, max(1, threads) + 1).astype(int)
    chunks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])]

    def work(rng):
        for i in rng:
            d = datas[i]
            d.ctrl[:] = ctrls[i]
            mujoco.mj_step(models[i], d, nstep=nsub)
            qpos[i], qvel[i], sens[i] = d.qpos, d.qvel, d.sensordata

    with ThreadPoolExecutor(max_workers=max(1, threads)) as ex:
        return _timed(lambda: list(ex.map(work, chunks)), num_envs * nsub, seconds)


def batched_sim_steps_per_s(
    model: mujoco.MjModel, num_envs: int, threads: int = 2, seconds: float = 2.0, nsub: int = 4,
    per_env_models: bool = True,
) -> float:
    """Physics steps/s of BatchedSim.step (state copy-back, divergence check and all)."""
    d0, ctrl = _standing_start(model)
    sim = BatchedSim(model, num_envs, threads=threads, per_env_models=per_env_models)
    try:
        sim.reset(None, np.tile(d0.qpos, (num_envs, 1)), np.tile(d0.qvel, (num_envs, 1)))
        ctrls = np.tile(ctrl, (num_envs, 1))
        return _timed(lambda: sim.step(ctrls, nsub), num_envs * nsub, seconds)
    finally:
        sim.close()


def compare(model: mujoco.MjModel, num_envs: int, threads: int = 2, seconds: float = 2.0, nsub: int = 4) -> dict:
    """The three probes back to back on one model; ratios are what to compare (this machine varies ~15%)."""
    raw = raw_physics_steps_per_s(model, num_envs, threads, seconds, nsub)
    pool = thread_pool_steps_per_s(model, num_envs, threads, seconds, nsub)
    batched = batched_sim_steps_per_s(model, num_envs, threads, seconds, nsub)
    return {
        "num_envs": num_envs, "threads": threads, "nsub": nsub,
        "raw_rollout_steps_per_s": raw, "thread_pool_steps_per_s": pool, "batched_sim_steps_per_s": batched,
        "batched_over_raw": batched / raw, "pool_over_batched": pool / batched,
    }
