"""StepOStone jobs: train a planner with rsl-rl PPO over the frozen controller (the recurrent depth model, or an MLP
on the state only), evaluate planners on the StepOStone suites (Table II)."""

from __future__ import annotations

from functools import partial
from typing import Any

import torch

from hilma.compile import spaces
from hilma.envs.stepostone import StepOStoneDomain, make_stepostone_env
from hilma.eval.policy_ref import load_controller
from hilma.eval.stepostone import NOMINAL_GAIT, evaluate_stepostone, plot_result, report_table
from hilma.eval.video.clip import VideoRequest
from hilma.learn.ppo import with_depth_actor
from hilma.run.context import JobContext
from hilma.run.jobs.ppo_planner import check_trainable, evaluate_on_suites, stats_line, train_ppo_planner
from hilma.spec.suite import StepOStoneSuite

# ---------------------------------------------------------------- train_planner (PPO)


def run_planner_job(ctx: JobContext) -> dict[str, Any]:
    stage = ctx.stage
    check_trainable(stage, "stepostone")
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
        "action_to_goal": _action_to_goal(stage.task),
        "planner_hz": 1.0 / env.swing_period, "task": "stepostone",
        "observation_normalization": "inside the exported model (empirical mean/std)",
        "units": "m, rad, m/s, rad/s; the course runs along the robot's start heading",
    }


def _action_to_goal(task) -> str:
    """What the controller gets from an action, as the task overrides the planner's command (deployment must too)."""
    text = ("clip(action, -1, 1) mapped linearly onto the Bezier residual ranges (14) and the CPG command ranges "
            "(vx, vy, yaw rate) of the frozen controller")
    if task.forward_speed_fixed:
        text += f"; vx is then set to {task.forward_speed_m_s} m/s"
    if task.course_steering:
        text += (f"; vy (the base frame's, left positive) = -{task.steering_gain_lateral} x the base's offset left "
                 f"of the course's line (m) and yaw rate (counter-clockwise positive) = {task.steering_gain_yaw} x "
                 "(the course's heading - the base's yaw, wrapped to [-pi, pi]) (rad), each clipped to its range")
    return text


_train_stats = stats_line(("progress", "Episode_Reward/progress"),
                          ("stones passed", "Episode_StepOStone/stones_passed"),
                          ("hit", "Episode_StepOStone/stones_hit"),
                          ("contact steps", "Episode_StepOStone/contact_step_rate"), ("fell", "Episode_StepOStone/fell"))


def _train(ctx: JobContext, env, controller) -> dict[str, Any]:
    depth = ctx.stage.observation.depth is not None
    out = train_ppo_planner(ctx, env, controller, policy_contract(env, ctx.stage), _train_stats,
                            "Episode_StepOStone/", with_depth_actor if depth else (lambda cfg: cfg),
                            "depth + GRU" if depth else "state only")
    return {**out, "depth": depth}


# ---------------------------------------------------------------- evaluate


def run_evaluate_job(ctx: JobContext) -> dict[str, Any]:
    """Every policy on every StepOStone suite the stage names (ppo_planner.evaluate_on_suites): Table II (with the
    stage's nominal_gait_row, the controller's nominal gait below the planners), and a video of each suite's first
    trial with the depth image inset (hilma.eval.stepostone_video)."""
    reference = (NOMINAL_GAIT, partial(evaluate_stepostone, nominal_gait=True)) if ctx.stage.nominal_gait_row else None
    return evaluate_on_suites(ctx, StepOStoneSuite, "stepostone", "stepostone", evaluate_stepostone, plot_result,
                              report_table, lambda path, suite: VideoRequest(path, 1), "trials", reference)
