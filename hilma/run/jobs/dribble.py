"""Dribble jobs: train a planner with rsl-rl PPO over the frozen controller, evaluate planners on the Dribble suites."""

from __future__ import annotations

import math
from typing import Any

import torch

from hilma.compile import spaces
from hilma.envs.dribble import DribbleDomain, make_dribble_env
from hilma.errors import HilmaUserError
from hilma.eval.dribble import evaluate_dribble, plot_result, report_table
from hilma.eval.stats import results_csv
from hilma.eval.policy_ref import load_controller, policy_identity
from hilma.eval.video.clip import VideoRequest
from hilma.learn.ppo import train_config
from hilma.run.context import JobContext
from hilma.run.jobs.ppo_loop import runner_and_checkpoint, train_and_export
from hilma.spec.experiment import TRAIN_DOMAIN
from hilma.spec.suite import DribbleSuiteBase, DribbleUTurnSuite
from hilma.store import read_job_spec
from hilma.storage import atomic_write_bytes, atomic_write_json

# ---------------------------------------------------------------- train_planner (PPO)


def run_planner_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    if stage.domain != TRAIN_DOMAIN:
        raise HilmaUserError(f"stage {stage.name}: a dribble planner trains in the training sim (domain: train); "
                             f"{stage.domain!r} is not built for it")
    if stage.planner_interval != "swing_phase":
        raise HilmaUserError(f"stage {stage.name}: planner_interval {stage.planner_interval!r} is not built for "
                             "dribble planners (built: swing_phase)")
    controller = ctx.inputs[stage.controller]
    torch.manual_seed(ctx.seed)
    # One process, the whole batch through the controller per step: throughput grows with num_envs.
    env = make_dribble_env(ctx.spec, load_controller(controller.path), DribbleDomain.training(ctx.spec.sim, stage.task),
                           stage.task, stage.observation, stage.budget.num_envs, randomization=stage.randomization,
                           training=True)
    try:
        return _train(ctx, env, controller)
    finally:
        env.close()


def policy_contract(env, stage) -> dict[str, Any]:
    return {
        "inputs": {"obs": env.obs_layout.names(), "blocks": [list(b) for b in env.obs_layout.blocks]},
        "outputs": {"actions": spaces.planner_action_layout().names()},
        "action_to_goal": "clip(action, -1, 1) mapped linearly onto the Bezier residual ranges (14) and the CPG "
                          "command ranges (vx, vy, yaw rate) of the frozen controller",
        "planner_hz": 1.0 / env.swing_period, "task": "dribble",
        "observation_normalization": "inside the exported model (empirical mean/std)",
        "units": "m, rad, m/s, rad/s; positions relative to the robot in its heading frame",
    }


def _train_stats(last: dict, iterations: int) -> str:
    def value(key: str) -> str:
        v = last.get(key)
        return f"{v:.2f}" if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"

    return (f"reward {value('Train/mean_reward')}  ep_len {value('Train/mean_episode_length')}  "
            f"ball_speed {value('Episode_Reward/ball_speed')}  ball_angle {value('Episode_Reward/ball_angle')}  "
            f"ball lost {value('Episode_Dribble/ball_lost')}  fell {value('Episode_Dribble/fell')}")


def _train(ctx: JobContext, env, controller) -> dict[str, Any]:
    stage = ctx.stage
    budget, alg = stage.budget, stage.algorithm
    if budget.iterations is None:
        raise HilmaUserError(f"stage {stage.name}: a PPO planner's budget is budget.iterations (PPO iterations)")
    cfg = train_config(alg, budget.checkpoint_every, stage.observation.privileged_critic,
                       tracking_uri=ctx.run.tracking_uri if ctx.run else "",
                       run_id=ctx.run.run_id if ctx.run else "", seed=ctx.seed)
    runner, found, rsl_log = runner_and_checkpoint(ctx, env, cfg)
    samples_per_it = alg.num_steps_per_env * env.num_envs
    done = train_and_export(ctx, runner, found, budget.iterations, samples_per_it, budget.max_wall_s, _train_stats,
                            rsl_log, policy_contract(env, stage))
    it, last = done["iterations"], done["last"]
    return {
        **{k: done[k] for k in ("iterations", "samples", "train_wall_s", "stopped_by", "policy")},
        "planner_steps": it * alg.num_steps_per_env,
        "train_metrics": {k: v for k, v in last.items() if k.startswith(("Train/", "Episode_Reward/",
                                                                         "Episode_Dribble/"))},
        "controller_hash": controller.hash, "domain": stage.domain, "artifacts": ["policy"],
        "nan_resets": env.ctrl.nan_resets,
        "summary": f"{it} PPO iterations, {it * samples_per_it:,} planner steps in {stage.domain}, "
                   f"{done['train_wall_s']:.0f} s",
    }


# ---------------------------------------------------------------- evaluate


def run_evaluate_job(ctx: JobContext) -> dict[str, Any]:
    """Every policy on every suite the stage names (`domains`: Dribble suites, each with its physics), a plot and
    an MLflow child run per (policy, suite), and the tables."""
    stage = ctx.stage
    suites = []
    for name in stage.domains:
        suite = ctx.spec.suites.get(name)
        if not isinstance(suite, DribbleSuiteBase):
            raise HilmaUserError(f"stage {stage.name}: domains names {name!r}; dribble planners are evaluated on "
                                 "dribble suites (they name their physics: dribble-tracking is the training sim)")
        suites.append(suite)
    results = []
    for name in stage.policies:
        inp = ctx.inputs[name]
        identity = policy_identity(name, inp.hash, read_job_spec(inp.path, name))
        for suite in suites:
            # A video of each U-turn's first episode (hilma.eval.dribble_video); where offscreen rendering is
            # unavailable the job says so in one line and goes on.
            video = (VideoRequest(ctx.dir / "videos" / f"{name}_{suite.name}.mp4", 1)
                     if isinstance(suite, DribbleUTurnSuite) else None)
            res = evaluate_dribble(inp, ctx.store, suite, suite.domain_name(), name, video, video_optional=True)
            ctx.log(f"{name} on {suite.name} ({suite.domain_name()}): {res['summary']}")
            if res.get("video_error"):
                ctx.log(f"no video: {res['video_error']}")
            png = ctx.dir / "plots" / f"{name}_{suite.name}.png"
            plot_result(res, png, suite)
            res["identity"] = identity
            files = [(png, "plots")] + ([(res["video"], "video")] if res.get("video") else [])
            ctx.log_evaluation({k: v for k, v in res.items() if k != "identity"}, identity, suite=suite.name,
                               domain=suite.domain_name(), files=files)
            results.append(res)
    md = report_table(results)
    atomic_write_bytes(ctx.dir / "table.md", md.encode())
    atomic_write_bytes(ctx.dir / "table.csv", results_csv(results).encode())
    atomic_write_json(ctx.dir / "results.json", {"results": results})
    artifacts = ["table.md", "table.csv", "results.json", "plots"] + (["videos"] if (ctx.dir / "videos").is_dir()
                                                                        else [])
    return {"results": [{k: v for k, v in r.items() if k != "episodes"} for r in results],
            "table": md, "artifacts": artifacts, "summary": "\n" + md}
