"""Baseline jobs: the motion_dataset (AMP's reference trot clips), train_baseline (one rsl-rl PPO policy on joint
targets: Reward Shaping, AMP, Motion Tracking), and an evaluate job that takes baselines beside planners."""

from __future__ import annotations

import contextlib
import hashlib
from pathlib import Path
from typing import Any

import torch

from hilma.compile import spaces
from hilma.envs.baseline_navload import make_baseline_env
from hilma.errors import HilmaUserError
from hilma.learn.amp import MOTIONS_FILE, amp_algorithm_cfg, load_motions, trot_clips, write_motions
from hilma.learn.ppo import HilmaOnPolicyRunner, load_latest_checkpoint
from hilma.run.context import JobContext
from hilma.run.jobs.ppo_loop import job_train_config, train_and_export
from hilma.tracking import TRAIN_SUCCESS_CURVE

SUCCESS_TAG = "Episode_NavLoad/success"  # the share of a PPO iteration's ended episodes with the load in the disc


def sha256_file(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


# ---------------------------------------------------------------- motion_dataset


def run_motion_dataset_job(ctx: JobContext) -> dict[str, Any]:
    """Trot clips from the nominal CPG + IK (MotionDatasetStage's [choice]), one frame per policy step."""
    stage, spec = ctx.stage, ctx.spec
    dt = spec.sim.policy_dt_s
    clips = trot_clips(spec.gait, spec.robot, dt, stage.clips, stage.clip_s, stage.zero_command_prob, ctx.seed + 4242)
    frames = clips["states"].shape[1]
    path = ctx.dir / MOTIONS_FILE
    write_motions(path, clips, dt, spaces.amp_state_layout(spec.robot).names())
    digest = sha256_file(path)
    n = stage.clips * (frames - 1)
    ctx.log(f"{stage.clips} CPG+IK trot clips of {frames} frames ({dt:g} s apart): {n:,} transitions, "
            f"sha256 {digest[:12]}")
    return {"clips": stage.clips, "frames_per_clip": frames, "frame_dt_s": dt, "transitions": n,
            "motions": MOTIONS_FILE, "motions_sha256": digest, "artifacts": [MOTIONS_FILE],
            "summary": f"{stage.clips} trot clips x {frames} frames from the CPG + IK ({n:,} expert transitions)"}


# ---------------------------------------------------------------- train_baseline


def baseline_train_config(ctx: JobContext, env) -> dict[str, Any]:
    stage = ctx.stage
    alg, budget = stage.algorithm, stage.budget
    cfg = job_train_config(ctx)
    cfg["logger"].update(curves={SUCCESS_TAG: TRAIN_SUCCESS_CURVE}, samples_per_it=alg.num_steps_per_env * env.num_envs)
    if alg.kind == "amp":
        motions = ctx.inputs[stage.motion_dataset]
        path = motions.path / MOTIONS_FILE
        want = motions.extra("motions_sha256")
        if not path.exists() or (want and sha256_file(path) != want):
            raise HilmaUserError(f"{path}: the motion clips of stage {stage.motion_dataset!r} are missing or "
                                 f"changed since that job wrote them; run again with --rerun {stage.motion_dataset}")
        dt = float(load_motions(path)["frame_dt_s"])
        if abs(dt - env.dt) > 1e-9:
            raise HilmaUserError(f"{path}: clips are {dt:g} s per frame, the baseline steps every {env.dt:g} s")
        samples = alg.num_steps_per_env * env.num_envs * (budget.iterations or 1)
        cfg["algorithm"].update(amp_algorithm_cfg(alg, path, env.amp_layout.size, samples))
    return cfg


def policy_contract(env, stage) -> dict[str, Any]:
    robot = env.cfg.robot
    return {
        "inputs": {"obs": env.obs_layout.names(), "blocks": [list(b) for b in env.obs_layout.blocks]},
        "outputs": {"actions": list(robot.joint_names)},
        "action_to_joint_target": "q_target = clip(default_joint_pos_rad + gravity_offset + action_scale_rad * "
                                  "clip(action, -action_clip, action_clip), joint range)",
        "action_scale_rad": robot.action_scale_rad, "action_clip": env.cfg.task.action_clip,
        "default_joint_pos_rad": list(robot.default_joint_pos_rad), "gravity_offset_rad": env.q_gravity_offset.tolist(),
        "policy_hz": 1.0 / env.dt, "history_steps": stage.observation.history_steps, "baseline": stage.algorithm.kind,
        "observation_normalization": "inside the exported model (empirical mean/std)",
        "units": "m, rad, m/s, rad/s; positions in the world frame as NavLoad's planner observes them",
    }


def _train_stats(last: dict, iterations: int) -> str:
    return (f"reward {last.get('Train/mean_reward', float('nan')):.2f}  "
            f"ep_len {last.get('Train/mean_episode_length', float('nan')):.0f}  "
            f"load-goal {last.get('Episode_NavLoad/final_load_goal_dist', float('nan')):.2f} m  "
            f"success {last.get(SUCCESS_TAG, float('nan')):.2f}")


def run_baseline_job(ctx: JobContext) -> dict[str, Any]:
    torch.manual_seed(ctx.seed)
    env = make_baseline_env(ctx.spec)
    try:
        return _train(ctx, env)
    finally:
        env.close()


def _train(ctx: JobContext, env) -> dict[str, Any]:
    stage = ctx.stage
    budget, alg = stage.budget, stage.algorithm
    cfg = baseline_train_config(ctx, env)
    rsl_log = ctx.dir / "rsl_rl.log"
    with open(rsl_log, "a") as log_file, contextlib.redirect_stdout(log_file):
        runner = HilmaOnPolicyRunner(env, cfg, log_dir=str(ctx.checkpoint_dir), device="cpu")
    total = budget.iterations or 1
    found = load_latest_checkpoint(ctx.checkpoint_dir, ctx.log)
    samples_per_it = alg.num_steps_per_env * env.num_envs
    done = train_and_export(ctx, runner, found, total, samples_per_it, budget.max_wall_s, _train_stats, rsl_log,
                            policy_contract(env, stage))
    it, last, progress = done["iterations"], done["last"], done["progress"]
    success = last.get(SUCCESS_TAG)
    return {
        **{k: done[k] for k in ("iterations", "samples", "train_wall_s", "stopped_by", "policy")},
        "method": alg.kind,
        "train_metrics": {k: v for k, v in last.items()
                          if k.startswith(("Train/", "Episode_Reward/", "Episode_NavLoad/", "Loss/amp"))},
        "artifacts": ["policy"], "nan_resets": env.nan_resets,
        "summary": f"{it} iterations, {it * samples_per_it:,} samples, {progress['wall_s']:.0f} s"
                   + (f"; {100 * success:.0f}% of the last training episodes ended with the load in the goal disc"
                      if success is not None else "; no training episode ended"),
    }


# ---------------------------------------------------------------- evaluate (planners and baselines)
