"""The train_controller job: PPO on the controller env, chunked with atomic checkpoints, export, evaluation."""

from __future__ import annotations

import contextlib
import copy
import time
from pathlib import Path
from typing import Any

import torch

from hilma.compile import spaces
from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.learn.export import export_actor
from hilma.learn.ppo import HilmaOnPolicyRunner, train_config
from hilma.run.context import JobContext
from hilma.run.store import pretrained_dirs
from hilma.errors import HilmaUserError
from hilma.storage import (atomic_write_bytes, atomic_write_json, load_checkpoint, load_latest_checkpoint,
                           read_json)
from hilma.spec.load import spec_hash

CHECKPOINT = "ppo.pt"


def make_env(ctx: JobContext, num_envs: int | None = None) -> ControllerEnv:
    stage = ctx.stage
    return ControllerEnv(ControllerEnvConfig(
        robot=ctx.robot, sim=ctx.sim, gait=ctx.gait, residual=ctx.residual, task=stage.task,
        observation=stage.observation, randomization=stage.randomization,
        num_envs=num_envs or stage.budget.num_envs, seed=ctx.seed))


def policy_contract(env: ControllerEnv, stage) -> dict[str, Any]:
    robot = env.cfg.robot
    return {
        "inputs": {"obs": env.actor_layout.names(), "blocks": [list(b) for b in env.actor_layout.blocks]},
        "outputs": {"actions": list(robot.joint_names)},
        "action_to_joint_target": ("q_target = clip(base + gravity_offset + action_scale_rad * clip(action, "
                                   "-action_clip, action_clip), joint range); base = IK(reference feet) if "
                                   "action_feedforward == 'reference_ik' else default_joint_pos_rad"),
        "action_scale_rad": robot.action_scale_rad, "action_clip": stage.task.action_clip,
        "action_feedforward": stage.task.action_feedforward,
        "default_joint_pos_rad": list(robot.default_joint_pos_rad),
        "gravity_offset_rad": env.q_gravity_offset.tolist(),
        "policy_hz": 1.0 / env.dt, "history_steps": stage.observation.history_steps,
        "observation_normalization": "inside the exported model (empirical mean/std)",
        "units": "rad, rad/s, m, m/s; attitude = roll, pitch, yaw (ZYX); angular velocity in the base frame",
    }


# Budget fields that only say how long to train: a job that differs from another only in these
# continues from the other's checkpoint instead of starting over ("extend the budget").
DURATION_FIELDS = ("iterations", "max_wall_s", "checkpoint_every")


def lineage_hash(job_spec: dict) -> str:
    spec = copy.deepcopy(job_spec)
    for f in DURATION_FIELDS:
        spec["stage"]["budget"].pop(f, None)
    spec["stage"].pop("eval_suite", None)  # evaluation does not change training
    spec.pop("suites", None)
    return spec_hash(spec)


def continue_from_lineage(ctx: JobContext, target_iterations: int) -> str | None:
    """Copy the furthest checkpoint (<= target) of a job of the same lineage into this job; its hash or None."""
    mine = lineage_hash(ctx.job.spec)
    best: tuple[int, Path] | None = None
    for d in [*ctx.store.root.glob("jobs/*"), *pretrained_dirs()]:
        spec = read_json(d / "spec.json")
        ckpt = d / "checkpoints" / CHECKPOINT
        if d == ctx.dir or not spec or spec.get("kind") != "train_controller" or not ckpt.exists():
            continue
        if lineage_hash(spec) != mine:
            continue
        try:
            it = int(load_checkpoint(ckpt)["iter"])
        except (HilmaUserError, KeyError, TypeError, ValueError):  # another job's damaged checkpoint: not a base
            ctx.log(f"{ckpt}: not a readable checkpoint; not continuing from it")
            continue
        if it <= target_iterations and (best is None or it > best[0]):
            best = (it, d)
    if best is None:
        return None
    it, d = best
    # atomically: a copy cut short would be this job's latest checkpoint, unreadable
    atomic_write_bytes(ctx.checkpoint_dir / CHECKPOINT, (d / "checkpoints" / CHECKPOINT).read_bytes())
    progress = read_json(d / "progress.json") or {"wall_s": 0.0}
    atomic_write_json(ctx.dir / "progress.json", {**progress, "continued_from": d.name, "continued_at": it})
    ctx.log(f"continuing job {d.name} (same spec but its budget) from iteration {it}")
    return d.name


def run_controller_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    budget, alg = stage.budget, stage.algorithm
    torch.manual_seed(ctx.seed)
    env = make_env(ctx)
    cfg = train_config(alg, budget.checkpoint_every, stage.observation.privileged_critic,
                       tracking_uri=ctx.run.tracking_uri if ctx.run else "",
                       run_id=ctx.run.run_id if ctx.run else "", seed=ctx.seed)
    rsl_log = ctx.dir / "rsl_rl.log"
    with open(rsl_log, "a") as log_file, contextlib.redirect_stdout(log_file):
        runner = HilmaOnPolicyRunner(env, cfg, log_dir=str(ctx.dir / "rsl_rl"), device="cpu")
    runner.checkpoint_path = ctx.checkpoint_dir / CHECKPOINT
    state = load_latest_checkpoint(runner.checkpoint_path, ctx.log)
    if state is None and continue_from_lineage(ctx, budget.iterations or 1):
        state = load_checkpoint(runner.checkpoint_path)
    progress_path = ctx.dir / "progress.json"
    # Training time so far belongs to the checkpoint: none (or none readable) means from scratch.
    progress = (read_json(progress_path) if state is not None else None) or {"wall_s": 0.0}
    if state is not None:
        runner.load_state(state)
        ctx.log(f"resuming from checkpoint at iteration {runner.current_learning_iteration}")
    total = budget.iterations or 1
    samples_per_it = alg.num_steps_per_env * env.num_envs
    stopped_by = "iterations"
    while runner.current_learning_iteration < total:
        chunk = min(budget.checkpoint_every, total - runner.current_learning_iteration)
        t0 = time.time()
        with open(rsl_log, "a") as log_file, contextlib.redirect_stdout(log_file):
            runner.learn(chunk, init_at_random_ep_len=runner.current_learning_iteration == 0)
            runner.save("")  # records current + 1 iterations completed
            runner.current_learning_iteration += 1  # learn() leaves it at the last iteration it ran
        progress["wall_s"] += time.time() - t0
        atomic_write_json(progress_path, progress)
        it = runner.current_learning_iteration
        last = runner.logger.writer.last if runner.logger.writer is not None else {}
        rate = chunk * samples_per_it / max(time.time() - t0, 1e-9)
        ctx.log(f"it {it}/{total}  reward {last.get('Train/mean_reward', float('nan')):.2f}  "
                f"ep_len {last.get('Train/mean_episode_length', float('nan')):.0f}  "
                f"foot_tracking {last.get('Episode_Reward/foot_tracking', float('nan')):.3f}  "
                f"{rate:,.0f} samples/s  ETA {(total - it) * samples_per_it / rate / 60:.1f} min")
        if budget.max_wall_s and progress["wall_s"] >= budget.max_wall_s:
            stopped_by = "max_wall_s"
            break
    it = runner.current_learning_iteration
    actor = runner.alg.get_policy()
    exported = export_actor(actor, ctx.dir / "policy", policy_contract(env, stage))
    torch.save({"actor_state_dict": actor.state_dict()}, ctx.dir / "policy" / "actor.pt")
    last = dict(runner.logger.writer.last) if runner.logger.writer is not None else {}
    result: dict[str, Any] = {
        "iterations": it, "samples": it * samples_per_it, "train_wall_s": round(progress["wall_s"], 1),
        "stopped_by": stopped_by, "policy": {k: f"policy/{v}" for k, v in exported.items()},
        "train_metrics": {k: v for k, v in last.items() if k.startswith(("Train/", "Episode_Reward/"))},
        "artifacts": ["policy"], "nan_resets": env.nan_resets,
        "continued_from": progress.get("continued_from"),
    }
    env.sim.close()
    if stage.eval_suite:
        from hilma.eval.tracking import evaluate_controller_job

        report = evaluate_controller_job(ctx, ctx.suite(stage.eval_suite), ctx.dir / "policy")
        result["eval"] = report
        result["artifacts"].append("eval")
    result["summary"] = (f"{it} iterations, {result['samples']:,} samples, {result['train_wall_s']:.0f} s"
                         + (f"; eval: {result['eval'].get('summary', '')}" if "eval" in result else ""))
    return result
