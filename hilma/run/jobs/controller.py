"""The train_controller job: PPO on the controller env with rsl-rl's own loop and checkpoints, export, evaluation."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.eval.controller import evaluate_controller, write_report
from hilma.eval.policy_ref import policy_identity
from hilma.learn.controller_policy import ACTOR_FILE, ControllerPolicy, load_actor
from hilma.run.context import JobContext
from hilma.run.jobs.ppo_loop import job_train_config, runner_and_checkpoint, train_and_export
from hilma.spec.suite import TrackingSuite


def make_env(ctx: JobContext, num_envs: int | None = None) -> ControllerEnv:
    return ControllerEnv(ControllerEnvConfig.for_job(ctx.spec, num_envs or ctx.stage.budget.num_envs))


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


def run_controller_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    budget, alg = stage.budget, stage.algorithm
    torch.manual_seed(ctx.seed)
    env = make_env(ctx)
    cfg = job_train_config(ctx)
    runner, found, rsl_log = runner_and_checkpoint(ctx, env, cfg)
    total = budget.iterations or 1
    samples_per_it = alg.num_steps_per_env * env.num_envs
    done = train_and_export(ctx, runner, found, total, samples_per_it, budget.max_wall_s, _train_stats, rsl_log,
                            policy_contract(env, stage))
    it, last = done["iterations"], done["last"]
    result: dict[str, Any] = {
        **{k: done[k] for k in ("iterations", "samples", "train_wall_s", "stopped_by", "policy")},
        "train_metrics": {k: v for k, v in last.items() if k.startswith(("Train/", "Episode_Reward/"))},
        "artifacts": ["policy"], "nan_resets": env.nan_resets,
        "continued_from": done["progress"].get("continued_from"),
    }
    env.sim.close()
    if stage.eval_suite:
        report = evaluate_controller_job(ctx, ctx.spec.suite(stage.eval_suite), step=it)
        result["eval"] = report
        result["artifacts"].append("eval")
    result["summary"] = (f"{it} iterations, {result['samples']:,} samples, {result['train_wall_s']:.0f} s"
                         + (f"; eval: {result['eval'].get('summary', '')}" if "eval" in result else ""))
    return result


def _train_stats(last: dict, iterations: int) -> str:
    """Reward, episode length and foot tracking of the last iteration; rsl-rl has none until an episode ends
    (a smoke run's 2 iterations are shorter than an episode): say so instead of printing nan."""
    def value(key: str) -> float | None:
        v = last.get(key)
        return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None

    reward, ep_len, foot = (value(k) for k in ("Train/mean_reward", "Train/mean_episode_length",
                                                "Episode_Reward/foot_tracking"))
    if reward is None:
        return f"reward n/a (no episode finished in {iterations} iterations)"
    return (f"reward {reward:.2f}  ep_len {'n/a' if ep_len is None else f'{ep_len:.0f}'}  "
            f"foot_tracking {'n/a' if foot is None else f'{foot:.3f}'}")


def evaluate_controller_job(ctx: JobContext, suite: TrackingSuite, step: int = 0) -> dict[str, Any]:
    """End of a train_controller job: evaluate the exported actor, write eval/report.{json,md} and a plot; the
    evaluation is a child run of the job's run (one per policy and suite, as every evaluation; a resumed job that
    evaluates again replaces it). `step`: the iterations trained (kept for callers; the child run logs at 0)."""
    actor = load_actor(ctx.spec, ctx.dir / ACTOR_FILE, ref=ctx.job.name)
    policy = ControllerPolicy(actor, name=f"{ctx.job.name}@{ctx.job.hash}", job_dir=ctx.dir)
    eval_dir = ctx.dir / "eval"
    out = evaluate_controller(policy, ctx.spec, suite, smoke=ctx.smoke, plots_dir=eval_dir)
    out["plots"] = [str(Path(p).relative_to(ctx.dir)) for p in out.get("plots", [])]
    out["report"] = "eval/report.json"
    write_report(out, eval_dir)
    # a child run of the job's run, as every evaluation is (hilma.tracking.log_evaluation)
    ctx.log_evaluation(out, policy_identity(ctx.job.name, ctx.job.hash, ctx.spec), suite=suite.name,
                       domain=suite.name, files=[(ctx.dir / p, "plots") for p in out["plots"]])
    ctx.log(f"eval: {out['summary']}")
    return out
