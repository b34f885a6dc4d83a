"""The controller env: spaces against the compiled spec, reward terms on hand-built states, seeds, NaN resets."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import SPECS
from hilma.compile import compile_experiment
from hilma.envs import locomotion_terms as terms
from hilma.envs.controller import ControllerEnv, ControllerEnvConfig
from hilma.spec.catalog import load_experiment
from hilma.spec.experiment import ControllerStage
from hilma.spec.gait import GaitSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.tasks.locomotion import LocomotionTask


def make_env(num_envs=4, seed=0, **stage_updates) -> ControllerEnv:
    stage = ControllerStage(name="c").model_copy(update=stage_updates)
    return ControllerEnv(ControllerEnvConfig(RobotSpec(), SimSpec(), GaitSpec(), ResidualSpec(), stage.task,
                                             stage.observation, stage.randomization, num_envs=num_envs, seed=seed))


def test_spaces_match_the_compiled_graph():
    exp, suites = load_experiment(SPECS / "controller" / "go1_trot.yaml")
    job = compile_experiment(exp, suites).job("controller")
    env = make_env()
    obs = env.get_observations()
    assert obs["policy"].shape == (4, job.env.observation["actor"]["size"])
    assert obs["privileged"].shape == (4, job.env.observation["privileged"]["size"])
    assert env.num_actions == job.env.action["size"] == 12
    assert env.max_episode_length == 4000  # 80 s at 50 Hz
    o, r, d, extras = env.step(torch.zeros(4, 12))
    assert r.shape == (4,) and d.shape == (4,) and extras["time_outs"].shape == (4,)
    # goal block of the observation is exactly the Bezier points of both pairs and the command
    goal = o["policy"][:, -17:].numpy()
    np.testing.assert_allclose(goal[:, :14], env.bezier_pairs.reshape(4, -1), atol=1e-6)
    np.testing.assert_allclose(goal[:, 14:], env.command, atol=1e-6)


def _state(n=2, **kw) -> terms.LocoState:
    base = dict(foot_pos_fp=np.zeros((n, 4, 3)), foot_target_fp=np.zeros((n, 4, 3)), is_swing=np.zeros((n, 4), bool),
                rpy=np.zeros((n, 3)), ang_vel_body=np.zeros((n, 3)), lin_vel_yaw=np.zeros((n, 3)),
                base_height=np.full(n, 0.285), command=np.zeros((n, 3)), yaw_error=np.zeros(n),
                action=np.zeros((n, 12)), last_action=np.zeros((n, 12)), torque=np.zeros((n, 12)),
                trunk_contact=np.zeros(n, bool))
    base.update(kw)
    return terms.LocoState(**base)


def test_reward_terms_on_hand_built_states():
    feet = np.zeros((2, 4, 3))
    feet[1, :, 0] = 0.1  # every foot 10 cm off in x
    s = _state(foot_pos_fp=feet)
    np.testing.assert_allclose(terms.foot_tracking(s, sigma_per_m=15.0), [1.0, np.exp(-1.5)])
    s = _state(command=np.array([[1.0, 0, 0], [1.0, 0, 0]]), lin_vel_yaw=np.array([[1.0, 0, 0], [0.5, 0, 0.2]]))
    np.testing.assert_allclose(terms.base_velocity_tracking(s, sigma_m2_s2=0.25), [1.0, np.exp(-1.0)])
    np.testing.assert_allclose(terms.lin_vel_z(s), [0.0, 0.04])
    s = _state(yaw_error=np.array([0.0, 0.3]), ang_vel_body=np.array([[0.1, 0.2, 0.0], [0, 0, 0.5]]),
               command=np.array([[0, 0, 0.0], [0, 0, 1.0]]))
    np.testing.assert_allclose(terms.yaw_tracking(s, sigma_rad=0.3), [1.0, np.exp(-1.0)])
    np.testing.assert_allclose(terms.yaw_rate_tracking(s, sigma_rad2_s2=0.25), [1.0, np.exp(-1.0)])
    np.testing.assert_allclose(terms.ang_vel_xy(s), [0.05, 0.0])
    s = _state(rpy=np.array([[0.1, 0.2, 3.0], [0, 0, 0]]), base_height=np.array([0.285, 0.185]))
    np.testing.assert_allclose(terms.orientation(s), [0.05, 0.0])
    np.testing.assert_allclose(terms.base_height(s, target_m=0.285), [0.0, 0.01])
    assert terms.tilt(s, max_rad=0.15).tolist() == [True, False]
    assert terms.base_too_low(s, min_height_m=0.2).tolist() == [False, True]


def test_unknown_reward_term_is_refused_with_the_spec():
    import pydantic

    with pytest.raises(pydantic.ValidationError, match="foot_trackin: unknown reward term"):
        LocomotionTask(rewards={"foot_trackin": {"weight": 1.0}})  # before any env is built (file:line: test_spec)


def test_same_seed_same_rollout():
    a, b = make_env(seed=3), make_env(seed=3)
    g = torch.Generator().manual_seed(0)
    for _ in range(20):
        act = torch.randn(4, 12, generator=g) * 0.3
        oa, ra, da, _ = a.step(act)
        ob, rb, db, _ = b.step(act)
        assert torch.equal(oa["policy"], ob["policy"]) and torch.equal(ra, rb) and torch.equal(da, db)
    c = make_env(seed=4)
    assert not torch.equal(c.get_observations()["policy"], a.get_observations()["policy"])


def test_stance_reference_is_the_touchdown_point():
    env = make_env(num_envs=2)
    for _ in range(40):
        before = env.is_swing.copy()
        env.step(torch.zeros(2, 12))
        touchdown = before & ~env.is_swing
        if touchdown.any():
            np.testing.assert_allclose(env.latched_world[touchdown], env.sensordata_feet[touchdown])
            np.testing.assert_allclose(env.target_fp[touchdown], env.foot_fp[touchdown], atol=1e-9)
            return
    raise AssertionError("no touchdown within 40 steps")


def test_nan_state_resets_that_env_only():
    env = make_env(num_envs=3)
    qpos = env.sim.qpos.copy()
    qpos[1, 7] = np.nan
    env.sim.reset([1], qpos[1:2], env.sim.qvel[1:2])
    env.episode_length_buf[:] = 5
    obs, rew, done, _ = env.step(torch.zeros(3, 12))
    assert done.tolist() == [0, 1, 0] and env.nan_resets == 1
    assert torch.isfinite(obs["policy"]).all() and torch.isfinite(rew).all()
    assert env.episode_length_buf.tolist() == [6, 0, 6]


def test_assigned_episode_lengths_drive_time_outs():
    env = make_env(num_envs=3)  # rsl-rl assigns random lengths at the start of training
    env.episode_length_buf = torch.tensor([0, env.max_episode_length - 1, 7])
    _, _, done, extras = env.step(torch.zeros(3, 12))
    assert done.tolist() == [0, 1, 0] and extras["time_outs"].tolist() == [False, True, False]
    assert env.episode_length_buf.tolist() == [1, 0, 8]


def test_stance_targets_follow_a_state_written_through_the_sim():
    from hilma.envs.frames import world_to_footprint

    env = make_env(num_envs=2)
    env.step(torch.zeros(2, 12))
    qpos = env.sim.qpos.copy()
    qpos[:, 0] += 0.3  # the robots move 30 cm behind the env's back; the stance feet stay latched in the world
    env.sim.reset(None, qpos, env.sim.qvel.copy())
    env._read()
    target = env.target_fp_next()
    _, next_swing, _ = env._refs_ahead
    stance = ~env.is_swing & ~next_swing
    assert stance.any()
    latched = world_to_footprint(env.latched_world, env.base_xy, env.rpy[:, 2])
    np.testing.assert_array_equal(target[stance], latched[stance])
