"""Dribble jobs: train a planner with rsl-rl PPO over the frozen controller, evaluate planners on the Dribble suites."""

from __future__ import annotations

from typing import Any

import torch

from hilma.compile import spaces
from hilma.envs.dribble import DribbleDomain, make_dribble_env
from hilma.eval.dribble import evaluate_dribble, plot_result, report_table
from hilma.eval.policy_ref import load_controller
from hilma.eval.video.clip import VideoRequest
from hilma.run.context import JobContext
from hilma.run.jobs.ppo_planner import check_trainable, evaluate_on_suites, stats_line, train_ppo_planner
from hilma.spec.suite import DribbleSuiteBase, DribbleUTurnSuite

# ---------------------------------------------------------------- train_planner (PPO)


def run_planner_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    check_trainable(stage, "dribble")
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


_train_stats = stats_line(("ball_speed", "Episode_Reward/ball_speed"), ("ball_angle", "Episode_Reward/ball_angle"),
                          ("ball lost", "Episode_Dribble/ball_lost"), ("fell", "Episode_Dribble/fell"))


def _train(ctx: JobContext, env, controller) -> dict[str, Any]:
    return train_ppo_planner(ctx, env, controller, policy_contract(env, ctx.stage), _train_stats, "Episode_Dribble/")


# ---------------------------------------------------------------- evaluate


def run_evaluate_job(ctx: JobContext) -> dict[str, Any]:
    """Every policy on every Dribble suite the stage names (ppo_planner.evaluate_on_suites), with a video of each
    U-turn's first episode (hilma.eval.dribble_video)."""
    return evaluate_on_suites(ctx, DribbleSuiteBase, "dribble", "dribble-tracking", evaluate_dribble, plot_result,
                              report_table, lambda path, suite: VideoRequest(path, 1)
                              if isinstance(suite, DribbleUTurnSuite) else None, "episodes")
