"""StepOStone jobs: train a planner with rsl-rl PPO over the frozen controller (the recurrent depth model, or an MLP
on the state only), evaluate planners on the StepOStone suites (Table II)."""

from __future__ import annotations

import math
from typing import Any

import torch

from hilma.compile import spaces
from hilma.envs.stepostone import StepOStoneDomain, make_stepostone_env
from hilma.errors import HilmaUserError
from hilma.eval.policy_ref import load_controller, policy_identity
from hilma.eval.stats import results_csv
from hilma.eval.stepostone import evaluate_stepostone, plot_result, report_table
from hilma.eval.video.clip import VideoRequest
from hilma.learn.ppo import train_config, with_depth_actor
from hilma.run.context import JobContext
from hilma.run.jobs.ppo_loop import runner_and_checkpoint, train_and_export
from hilma.spec.experiment import TRAIN_DOMAIN
from hilma.spec.suite import StepOStoneSuite
from hilma.store import read_job_spec
from hilma.storage import atomic_write_bytes, atomic_write_json

# ---------------------------------------------------------------- train_planner (PPO)


def run_planner_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    if stage.domain != TRAIN_DOMAIN:
        raise HilmaUserError(f"stage {stage.name}: a stepostone planner trains in the training sim (domain: "
                             f"train); {stage.domain!r} is not built for it")
    if stage.planner_interval != "swing_phase":
        raise HilmaUserError(f"stage {stage.name}: planner_interval {stage.planner_interval!r} is not built for "
                             "stepostone planners (built: swing_phase)")
    controller = ctx.inputs[stage.controller]
    torch.manual_seed(ctx.seed)
    env = make_stepostone_env(ctx.spec, load_controller(controller.path), StepOStoneDomain.training(ctx.spec.sim),
                              stage.task, stage.observation, stage.budget.num_envs, randomization=stage.randomization)
    try:
        return _train(ctx, env, controller)
    finally:
        env.close()


def policy_contract(env, stage) -> dict[str, Any]:
    depth = stage.observation.depth
    inputs: dict[str, Any] = {"obs": env.obs_layout.names(), "blocks": [list(b) for b in env.obs_layout.blocks]}
    if depth is not None:
        inputs["depth"] = {"shape": [1, depth.height, depth.width], "camera": depth.model_dump(mode="json"),
                           "values": "planar depth clipped to [near_m, far_m], scaled to [0, 1]"}
        inputs["h_in"] = "GRU state (1, B, 64), zeros at an episode's start; h_out is the next step's h_in"
    return {
        "inputs": inputs,
        "outputs": {"actions": spaces.planner_action_layout().names()},
        "recurrent": depth is not None,
        "action_to_goal": "clip(action, -1, 1) mapped linearly onto the Bezier residual ranges (14) and the CPG "
                          "command ranges (vx, vy, yaw rate) of the frozen controller",
        "planner_hz": 1.0 / env.swing_period, "task": "stepostone",
        "observation_normalization": "inside the exported model (empirical mean/std)",
        "units": "m, rad, m/s, rad/s; the course runs along the robot's start heading",
    }


def _train_stats(last: dict, iterations: int) -> str:
    def value(key: str) -> str:
        v = last.get(key)
        return f"{v:.2f}" if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"

    return (f"reward {value('Train/mean_reward')}  ep_len {value('Train/mean_episode_length')}  "
            f"progress {value('Episode_Reward/progress')}  stones passed {value('Episode_StepOStone/stones_passed')}  "
            f"contact steps {value('Episode_StepOStone/contact_step_rate')}  fell {value('Episode_StepOStone/fell')}")


def _train(ctx: JobContext, env, controller) -> dict[str, Any]:
    stage = ctx.stage
    budget, alg = stage.budget, stage.algorithm
    if budget.iterations is None:
        raise HilmaUserError(f"stage {stage.name}: a PPO planner's budget is budget.iterations (PPO iterations)")
    cfg = train_config(alg, budget.checkpoint_every, stage.observation.privileged_critic,
                       tracking_uri=ctx.run.tracking_uri if ctx.run else "",
                       run_id=ctx.run.run_id if ctx.run else "", seed=ctx.seed)
    if stage.observation.depth is not None:
        cfg = with_depth_actor(cfg)
    runner, found, rsl_log = runner_and_checkpoint(ctx, env, cfg)
    samples_per_it = alg.num_steps_per_env * env.num_envs
    done = train_and_export(ctx, runner, found, budget.iterations, samples_per_it, budget.max_wall_s, _train_stats,
                            rsl_log, policy_contract(env, stage))
    it, last = done["iterations"], done["last"]
    return {
        **{k: done[k] for k in ("iterations", "samples", "train_wall_s", "stopped_by", "policy")},
        "planner_steps": it * alg.num_steps_per_env,
        "train_metrics": {k: v for k, v in last.items() if k.startswith(("Train/", "Episode_Reward/",
                                                                         "Episode_StepOStone/"))},
        "controller_hash": controller.hash, "domain": stage.domain, "artifacts": ["policy"],
        "depth": stage.observation.depth is not None, "nan_resets": env.ctrl.nan_resets,
        "summary": f"{it} PPO iterations, {it * samples_per_it:,} planner steps in {stage.domain} "
                   f"({'depth + GRU' if stage.observation.depth is not None else 'state only'}), "
                   f"{done['train_wall_s']:.0f} s",
    }


# ---------------------------------------------------------------- evaluate


def run_evaluate_job(ctx: JobContext) -> dict[str, Any]:
    """Every policy on every suite the stage names (`domains`: StepOStone suites, each with its physics), a plot and
    an MLflow child run per (policy, suite), and Table II."""
    stage = ctx.stage
    suites = []
    for name in stage.domains:
        suite = ctx.spec.suites.get(name)
        if not isinstance(suite, StepOStoneSuite):
            raise HilmaUserError(f"stage {stage.name}: domains names {name!r}; stepostone planners are evaluated on "
                                 "stepostone suites (they name their physics: stepostone is the training sim)")
        suites.append(suite)
    results = []
    for name in stage.policies:
        inp = ctx.inputs[name]
        identity = policy_identity(name, inp.hash, read_job_spec(inp.path, name))
        for suite in suites:
            # A video of each suite's first trial with the depth image inset (hilma.eval.stepostone_video); where
            # offscreen rendering is unavailable the job says so in one line and goes on.
            video = VideoRequest(ctx.dir / "videos" / f"{name}_{suite.name}.mp4", 1)
            res = evaluate_stepostone(inp, ctx.store, suite, suite.domain_name(), name, video, video_optional=True)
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
    return {"results": [{k: v for k, v in r.items() if k != "trials"} for r in results],
            "table": md, "artifacts": artifacts, "summary": "\n" + md}
