"""The stand job: the robot holds its default pose under joint PD; reports trunk height and drift."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from hilma.run.context import JobContext
from hilma.storage import atomic_torch_save, load_latest_checkpoint
from hilma.sim.scene import build_scene, home_state

CHUNK_S = 0.5  # checkpoint cadence in simulated seconds


def run_stand_job(ctx: JobContext) -> dict[str, Any]:
    stage, robot, sim = ctx.stage, ctx.spec.robot, ctx.spec.sim
    import torch

    model = build_scene(robot, sim)
    qpos0, qvel0 = home_state(model)
    rng = np.random.default_rng(ctx.seed)
    datas = [mujoco.MjData(model) for _ in range(stage.num_envs)]
    total_steps = int(round(stage.duration_s / sim.timestep_s))
    chunk = max(1, int(round(CHUNK_S / sim.timestep_s)))
    ckpt_path = ctx.checkpoint_dir / "stand.pt"
    step, heights = 0, []
    ck = load_latest_checkpoint(ckpt_path, ctx.log)
    if ck is not None:
        step = int(ck["step"])
        heights = ck["heights"].tolist()
        for d, qp, qv in zip(datas, ck["qpos"].numpy(), ck["qvel"].numpy()):
            d.qpos[:], d.qvel[:] = qp, qv
        ctx.log(f"resuming from checkpoint at t = {step * sim.timestep_s:.2f} s")
        ctx.resumed_at(step)
    else:
        ctx.resumed_at(None)
        for d in datas:
            d.qpos[:] = qpos0
            d.qpos[2] += rng.uniform(-0.005, 0.005)  # envs differ slightly, from the seed
            d.qvel[:] = qvel0
    ctrl = np.asarray(robot.default_joint_pos_rad)
    for d in datas:
        d.ctrl[:] = ctrl
        mujoco.mj_forward(model, d)
    bar = ctx.progress(total_steps, "physics steps", start=step)
    while step < total_steps:
        n = min(chunk, total_steps - step)
        for d in datas:
            mujoco.mj_step(model, d, nstep=n)
        step += n
        bar.set(step)
        h = float(np.mean([d.qpos[2] for d in datas]))
        heights.append(h)
        ctx.metrics({"stand/trunk_height_m": h}, step)
        ctx.flush_metrics()  # logged before the checkpoint that holds it
        atomic_torch_save({"step": step, "heights": torch.tensor(heights),
                           "qpos": torch.tensor(np.stack([d.qpos for d in datas])),
                           "qvel": torch.tensor(np.stack([d.qvel for d in datas]))}, ckpt_path)
    bar.close()
    final = np.stack([d.qpos.copy() for d in datas])
    drift = float(np.max(np.linalg.norm(final[:, :2] - qpos0[:2], axis=1)))
    height = float(np.mean(final[:, 2]))
    upright = bool(np.all(final[:, 2] > 0.2))
    summary = f"trunk height {height:.3f} m, max xy drift {drift * 100:.2f} cm, upright={upright}"
    ctx.log(summary)
    return {"metrics": {"trunk_height_m": height, "xy_drift_m": drift, "upright": upright},
            "samples": int(step * stage.num_envs), "summary": summary}
