"""The left-right mirror of planner observations and actions agrees with the env and the gait it drives."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hilma.compile.symmetry import planner_action_mirror, planner_obs_mirror
from hilma.envs.navload import Episode
from hilma.errors import NotImplementedInHilma
from hilma.gait.bezier import pair_params_to_legs, reference_foot_targets
from hilma.gait.go1 import NEUTRAL_FOOT_XY
from hilma.learn.augment import mirrored_sampler
from hilma.learn.replay import ReplayBuffer
from hilma.spec.base import rng
from hilma.spec.gait import GaitSpec
from hilma.spec.observation import ObservationSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.task import NavLoadTask
from tests.test_navload import make_env

OBS = ObservationSpec(history_steps=0, privileged_critic=False)
SWAP_LEFT_RIGHT = [1, 0, 3, 2]  # FL, FR, RL, RR -> FR, FL, RR, RL


def mirror_episode(ep: Episode) -> Episode:
    (x, y, yaw), (lx, ly), (gx, gy) = ep.robot_xy_yaw, ep.load_xy, ep.goal_xy
    return Episode((x, -y, -yaw), (lx, -ly), (gx, -gy))


@pytest.mark.parametrize("robot_frame_obs", [True, False])
def test_observation_mirror_matches_the_mirrored_episode(robot_frame_obs):
    task = NavLoadTask(robot_frame_obs=robot_frame_obs)
    ep = Episode(robot_xy_yaw=(0.1, 0.2, 0.4), load_xy=(1.0, 0.3), goal_xy=(0.6, 1.2))
    env = make_env(task=task, num_envs=2, episodes=[ep, mirror_episode(ep)])
    obs = env.reset()
    mirror = planner_obs_mirror(task, OBS)
    np.testing.assert_allclose(mirror(mirror(obs)), obs)  # an involution
    phase = env.obs_layout.slices()["phase_sin_cos"]
    rest = np.ones(obs.shape[1], dtype=bool)
    rest[phase] = False
    # Both envs share one clock: the mirrored robot's phase differs by pi, everything else is the mirror.
    np.testing.assert_allclose(mirror(obs[0])[rest], obs[1][rest], atol=2e-3)
    np.testing.assert_allclose(mirror(obs[0])[phase], -obs[1][phase], atol=1e-6)
    assert obs[0][env.obs_layout.slices()["goal_pos"]][1] > 0.5  # the episode is not its own mirror


def test_action_mirror_mirrors_the_foot_references_half_a_cycle_later():
    env = make_env(num_envs=1)
    gait, mirror = GaitSpec(), planner_action_mirror(ResidualSpec(), GaitSpec())
    action = np.random.default_rng(0).uniform(-1, 1, size=(1, 17))
    np.testing.assert_allclose(mirror(mirror(action)), action)

    def refs(a, phi):
        pairs, cmd = env.action_to_goal(a)
        pos, swing, _ = reference_foot_targets(np.array([phi]), cmd, pair_params_to_legs(pairs),
                                               period_s=gait.period_s, step_height_m=gait.step_height_m,
                                               neutral_xy=NEUTRAL_FOOT_XY)
        return pos[0], swing[0]

    for phi in (0.1, 1.3, 2.9, 4.0, 5.5):
        pos, swing = refs(action, phi)
        pos_m, swing_m = refs(mirror(action), phi + np.pi)
        np.testing.assert_array_equal(swing_m, swing[SWAP_LEFT_RIGHT])
        np.testing.assert_allclose(pos_m, pos[SWAP_LEFT_RIGHT] * [1.0, -1.0, 1.0], atol=1e-12)
        assert swing.any() and np.abs(pos[swing, 1] - pos[SWAP_LEFT_RIGHT][swing, 1]).max() > 0.01


def test_action_mirror_refuses_asymmetric_ranges():
    with pytest.raises(NotImplementedInHilma, match="symmetric"):
        planner_action_mirror(ResidualSpec(), GaitSpec(vy_m_s=rng(-0.2, 0.3)))


def test_mirrored_sampler_mirrors_about_half_of_the_rows_and_keeps_rewards():
    task = NavLoadTask()
    obs_m, act_m = planner_obs_mirror(task, OBS), planner_action_mirror(ResidualSpec(), GaitSpec())
    buf = ReplayBuffer(4, 20, 17)
    g = torch.Generator().manual_seed(0)
    obs, act = torch.randn(1, 20, generator=g), torch.randn(1, 17, generator=g)
    buf.add(obs, act, torch.tensor([0.7]), obs + 1, torch.tensor([0.0]))
    sample = mirrored_sampler(lambda n: buf.sample(n, g), obs_m, act_m, torch.Generator().manual_seed(1))
    b = sample(1000)
    flipped = (b["obs"] != obs).any(1)
    assert 400 < int(flipped.sum()) < 600
    torch.testing.assert_close(b["obs"][flipped], obs_m(obs).expand(int(flipped.sum()), -1))
    torch.testing.assert_close(b["next_obs"][flipped], obs_m(obs + 1).expand(int(flipped.sum()), -1))
    torch.testing.assert_close(b["action"][flipped], act_m(act).expand(int(flipped.sum()), -1))
    torch.testing.assert_close(b["action"][~flipped], act.expand(int((~flipped).sum()), -1))
    assert (b["reward"] == 0.7).all()
