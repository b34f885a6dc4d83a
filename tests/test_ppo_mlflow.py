"""PPO metrics in MLflow: a tiny real rsl-rl training logs through hilma.tracking.MlflowLogWriter into an sqlite
store, and the store read back holds one value per iteration for the loss and reward keys, at the right steps."""

from __future__ import annotations

import contextlib
import io
import math

import pytest
import torch
from mlflow.tracking import MlflowClient

from hilma.learn.ppo import HilmaOnPolicyRunner, train_config
from hilma.spec.algorithm import PPOSpec
from hilma.spec.experiment import ControllerStage
from hilma.tracking import Run
from test_controller_env import make_env

NUM_ENVS, STEPS = 8, 8
LOSSES = ("Loss/value", "Loss/surrogate", "Loss/entropy", "Loss/learning_rate")
EPISODE = ("Train/mean_reward", "Train/mean_episode_length")


def test_ppo_iterations_arrive_in_mlflow_one_value_per_step(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    run = Run.create(uri, "ppo_test", tmp_path, "controller", tags={"kind": "train_controller"})
    torch.manual_seed(0)
    # 0.1 s episodes (5 policy steps): every iteration of 8 steps per env ends episodes, so the episode
    # metrics (logged only when some episode ended) appear in each iteration too.
    task = ControllerStage(name="c").task.model_copy(update={"episode_length_s": 0.1})
    env = make_env(num_envs=NUM_ENVS, task=task)
    assert env.max_episode_length == 5
    steps = []  # (reward, done) of every env step, to recompute the episode metrics here
    env_step = env.step

    def recording_step(actions):
        obs, reward, done, extras = env_step(actions)
        steps.append((reward.clone(), done.clone()))
        return obs, reward, done, extras

    env.step = recording_step
    cfg = train_config(PPOSpec(num_steps_per_env=STEPS, num_learning_epochs=1, num_mini_batches=2),
                       checkpoint_every=1000, privileged_critic=True, tracking_uri=uri, run_id=run.run_id)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = HilmaOnPolicyRunner(env, cfg, log_dir=str(tmp_path / "rsl"), device="cpu")
        runner.learn(2)  # iterations 0 and 1
        # then one more chunk the way the controller job continues (hilma.run.jobs.controller): iteration 2
        runner.current_learning_iteration += 1
        runner.learn(1)
    writer = runner.logger.writer
    run.end()

    c = MlflowClient(tracking_uri=uri)
    info = c.get_run(run.run_id)
    assert info.info.status == "FINISHED" and info.data.tags["kind"] == "train_controller"
    keys = set(info.data.metrics)
    for key in LOSSES + EPISODE + ("Policy/mean_std", "Perf/total_fps", "Episode_Reward/foot_tracking",
                                   "Episode_Termination/time_out"):
        assert key in keys, (key, sorted(keys))
    for key in LOSSES + EPISODE + ("Policy/mean_std", "Episode_Reward/foot_tracking"):
        hist = c.get_metric_history(run.run_id, key)
        assert sorted(m.step for m in hist) == [0, 1, 2], (key, [m.step for m in hist])
        assert all(math.isfinite(m.value) for m in hist), key
        last = max(hist, key=lambda m: m.step)
        assert last.value == writer.last[key]  # the store holds what rsl-rl logged, unrounded
    # every episode times out after 5 steps: the mean episode length is exactly 5 and time_out the only ending
    for m in c.get_metric_history(run.run_id, "Train/mean_episode_length"):
        assert m.value == 5.0
    assert all(m.value == 1.0 for m in c.get_metric_history(run.run_id, "Episode_Termination/time_out"))
    # the adaptive schedule moves the spec's learning rate by factors of 1.5, once per minibatch update
    for m in c.get_metric_history(run.run_id, "Loss/learning_rate"):
        k = math.log(m.value / 1e-3, 1.5)
        assert abs(k - round(k)) < 1e-6 and abs(round(k)) <= 2 * (m.step + 1), m
    # Train/mean_reward at iteration k: the mean return of every episode finished by its end (< 100 of them)
    assert len(steps) == 3 * STEPS
    returns, running, expected = [], torch.zeros(NUM_ENVS), {}
    for t, (reward, done) in enumerate(steps):
        running += reward
        returns += running[done > 0].tolist()
        running[done > 0] = 0.0
        if (t + 1) % STEPS == 0:
            expected[t // STEPS] = sum(returns) / len(returns)
    assert len(returns) == NUM_ENVS * (3 * STEPS // 5)
    got = {m.step: m.value for m in c.get_metric_history(run.run_id, "Train/mean_reward")}
    assert got == pytest.approx(expected, rel=1e-5)
    assert len(set(got.values())) == 3  # the values differ: the check can tell the steps apart

def test_writer_without_a_run_logs_nothing_but_keeps_the_last_values(tmp_path):
    from hilma.tracking import MlflowLogWriter

    w = MlflowLogWriter(log_dir=str(tmp_path), tracking_uri="", run_id="")
    w.add_scalar("Loss/value", torch.tensor(0.25), 3)
    w.add_scalar("Loss/value", 0.5, 4)
    w.save_model("x", 4)
    w.stop()
    assert w.run is None and w.last == {"Loss/value": 0.5}
    assert not (tmp_path / "mlflow.db").exists()


def test_metric_names_are_made_acceptable_to_mlflow(tmp_path):
    """rsl-rl keys may start with '/' or hold spaces, which MLflow refuses: the Run rewrites them."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    run = Run.create(uri, "names", tmp_path, "r", tags={})
    run.metric("/Loss/value", 1.5, 0)
    run.metric("Episode/mean reward", 2.0, 0)
    run.metric("Episode/mean reward", 3.0, 1)
    run.end()
    c = MlflowClient(tracking_uri=uri)
    assert set(c.get_run(run.run_id).data.metrics) == {"Loss/value", "Episode/mean_reward"}
    assert [(m.step, m.value) for m in sorted(c.get_metric_history(run.run_id, "Episode/mean_reward"),
                                              key=lambda m: m.step)] == [(0, 2.0), (1, 3.0)]
