"""rsl-rl-lib PPO on the controller env: a short real training improves its return; checkpoints resume exactly."""

from __future__ import annotations

import statistics

import torch

from hilma.learn.ppo import HilmaOnPolicyRunner, latest_checkpoint, train_config
from hilma.spec.algorithm import PPOSpec
from test_controller_env import make_env


def _runner(tmp_path, num_envs=32, seed=0):
    torch.manual_seed(seed)
    env = make_env(num_envs=num_envs, seed=seed)
    cfg = train_config(PPOSpec(num_steps_per_env=24), checkpoint_every=1000, privileged_critic=True)
    return HilmaOnPolicyRunner(env, cfg, log_dir=str(tmp_path / "rsl"), device="cpu")


def test_short_training_improves_return(tmp_path, capsys):
    runner = _runner(tmp_path, num_envs=64)
    returns = []
    for _ in range(8):
        runner.learn(5, init_at_random_ep_len=False)
        returns.append(runner.logger.writer.last.get("Train/mean_episode_length", 0.0))
    # Early on, the learnable signal is survival: episodes get longer as the policy stops falling.
    assert statistics.mean(returns[-2:]) > 1.3 * statistics.mean(returns[:2]), returns


def test_checkpoint_resume_restores_weights_and_iteration(tmp_path, capsys):
    runner = _runner(tmp_path)
    runner.learn(2)  # rsl-rl saves after iteration 0 (save_interval) and at the end (iteration 1)
    assert sorted(p.name for p in (tmp_path / "rsl").glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    saved = {k: v.clone() for k, v in runner.alg.get_policy().state_dict().items()}
    fresh = _runner(tmp_path, seed=1)  # different init
    fresh.load(str(latest_checkpoint(tmp_path / "rsl")))
    assert fresh.current_learning_iteration == 2  # learn() goes on with the third iteration
    for k, v in fresh.alg.get_policy().state_dict().items():
        assert torch.equal(v, saved[k]), k
