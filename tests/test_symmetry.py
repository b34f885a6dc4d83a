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
from hilma.spec.tasks.navload import NavLoadTask
from test_navload import make_env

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


def test_observation_mirror_mirrors_the_load_history():
    """With load_history_steps, a load seen sliding one way and its mirror seen sliding the other (hand-set
    sightings in the mirrored episode) observe as mirrors."""
    task = NavLoadTask(load_history_steps=2)
    ep = Episode(robot_xy_yaw=(0.1, 0.2, 0.4), load_xy=(1.0, 0.3), goal_xy=(0.6, 1.2))
    env = make_env(task=task, num_envs=2, episodes=[ep, mirror_episode(ep)])
    env.reset()
    env.load_history[0] = [(0.9, 0.2), (0.7, 0.1)]
    env.load_history[1] = [(0.9, -0.2), (0.7, -0.1)]
    obs = env.observe()
    sl = env.obs_layout.slices()["load_motion_heading_frame"]
    assert np.abs(obs[0, sl]).max() > 0.1
    mirror = planner_obs_mirror(task, OBS)
    np.testing.assert_allclose(mirror(mirror(obs)), obs)
    np.testing.assert_allclose(mirror(obs[0])[sl], obs[1][sl], atol=3e-3)


def _quat_from_rpy(roll, pitch, yaw):
    """wxyz quaternion of ZYX Euler angles: qz(yaw) * qy(pitch) * qx(roll)."""
    cr, sr, cp, sp = np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr])


def test_observation_mirror_flips_roll_yaw_and_the_body_rates_of_a_tilted_spinning_robot():
    task = NavLoadTask()
    env = make_env(task=task, num_envs=2)
    env.reset()
    sim = env.ctrl.sim
    qpos, qvel = sim.qpos.copy(), np.zeros((2, sim.nv))
    qpos[1, 1] = -qpos[0, 1]
    qpos[0, 3:7], qpos[1, 3:7] = _quat_from_rpy(0.2, -0.15, 0.5), _quat_from_rpy(-0.2, -0.15, -0.5)
    qvel[0, 3:6], qvel[1, 3:6] = (0.4, -0.3, 0.6), (-0.4, -0.3, -0.6)  # free joint: body-frame rates
    env.goal[1] = env.goal[0] * (1, -1)
    load = env.load_qpos
    qpos[1, load:load + 2] = qpos[0, load:load + 2] * (1, -1)
    sim.reset(None, qpos, qvel)
    env.ctrl._read()
    obs = env.observe()
    sl = env.obs_layout.slices()
    np.testing.assert_allclose(obs[0, sl["attitude_rpy"]], [0.2, -0.15, 0.5], atol=1e-6)
    assert np.abs(obs[0, sl["base_ang_vel"]]).min() > 0.2
    mirrored = planner_obs_mirror(task, OBS)(obs[0])
    for block in ("attitude_rpy", "base_ang_vel", "robot_pose", "load_pos", "goal_pos",
                  "load_minus_robot_heading_frame", "goal_minus_load_heading_frame"):
        np.testing.assert_allclose(mirrored[sl[block]], obs[1, sl[block]], atol=1e-5, err_msg=block)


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


def test_action_mirror_refuses_asymmetric_ranges_and_the_spec_leaves_off_out():
    with pytest.raises(NotImplementedInHilma, match="symmetric"):
        planner_action_mirror(ResidualSpec(), GaitSpec(vy_m_s=rng(-0.2, 0.3)))
    from hilma.spec.algorithm import DroQSpec

    assert "mirror_augmentation" not in DroQSpec().model_dump()  # off: earlier hashes hold
    on = DroQSpec(mirror_augmentation=True).model_dump()
    assert DroQSpec.model_validate(on).mirror_augmentation  # a stored spec loads back


def test_mirror_augmentation_on_an_asymmetric_gait_is_a_compile_error():
    from conftest import SPECS
    from hilma.compile import compile_experiment
    from hilma.errors import HilmaUserError
    from hilma.spec.catalog import load_experiment

    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", [
        "stages.base_planner.algorithm.mirror_augmentation=true", "gait.vy_m_s={low: -0.2, high: 0.3}"])
    with pytest.raises(HilmaUserError, match="base_planner.algorithm.mirror_augmentation: .*symmetric"):
        compile_experiment(exp, suites)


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


# ---------------------------------------------------------------- Dribble, and PPO's symmetry


@pytest.fixture(scope="module")
def dribble_spec():
    from conftest import SPECS
    from hilma.compile import compile_experiment
    from hilma.spec.catalog import load_experiment

    exp, suites = load_experiment(SPECS / "dribble.yaml")
    return compile_experiment(exp, suites).job("dribble_planner").spec


def _mirrored_dribble_pair(spec):
    """Two Dribble envs on one clock, the second the first's mirror: yaw, ball offset, command, the observed ball
    and robot histories (hand-set sightings), the ball's velocity."""
    from hilma.envs.dribble import DribbleDomain, DribbleEpisode, make_dribble_env
    from hilma.eval.policy_ref import load_controller
    from hilma.store import pretrained_dir

    task = spec.stage.task
    eps = [DribbleEpisode(robot_yaw=0.4, ball_offset_m=(0.5, 0.15), ball_mass_kg=0.2, drag_coefficient=0.4),
           DribbleEpisode(robot_yaw=-0.4, ball_offset_m=(0.5, -0.15), ball_mass_kg=0.2, drag_coefficient=0.4)]
    env = make_dribble_env(spec, load_controller(pretrained_dir("go1_trot")), DribbleDomain.training(spec.sim, task),
                           task, spec.stage.observation, 2, training=False, episodes=eps, seed=0)
    env.reset()
    env.command[0], env.command[1] = (0.6, 0.9), (0.6, -0.9)
    rng_ = np.random.default_rng(1)
    ball = rng_.uniform(-1, 1, size=env.ball_hist.shape[1:])
    robot = rng_.uniform(-1, 1, size=env.robot_hist.shape[1:])
    env.ball_hist[0], env.ball_hist[1] = ball, ball * (1, -1)
    env.robot_hist[0], env.robot_hist[1] = robot, robot * (1, -1)
    env.ball_vel[0], env.ball_vel[1] = (0.3, 0.2), (0.3, -0.2)
    # a tilted robot moving and spinning, and its mirror (free joint: world linear, body-frame angular velocity)
    sim = env.ctrl.sim
    qpos, qvel = sim.qpos.copy(), np.zeros((2, sim.nv))
    qpos[0, 3:7], qpos[1, 3:7] = _quat_from_rpy(0.1, -0.05, 0.4), _quat_from_rpy(-0.1, -0.05, -0.4)
    qvel[0, :3], qvel[1, :3] = (0.3, 0.25, 0.0), (0.3, -0.25, 0.0)
    qvel[0, 3:6], qvel[1, 3:6] = (0.4, -0.3, 0.6), (-0.4, -0.3, -0.6)
    sim.reset(None, qpos, qvel)
    env.ctrl._read()
    return env


def test_dribble_observation_and_critic_mirrors_match_the_mirrored_episode(dribble_spec):
    from hilma.compile.symmetry import planner_critic_mirror

    env = _mirrored_dribble_pair(dribble_spec)
    task, obs_spec = dribble_spec.stage.task, dribble_spec.stage.observation
    obs, critic = env.observe(), env.critic_observation()
    env.close()
    mirror, critic_mirror = planner_obs_mirror(task, obs_spec), planner_critic_mirror(task, obs_spec)
    np.testing.assert_allclose(mirror(mirror(obs)), obs)
    sl = env.obs_layout.slices()
    rest = np.ones(obs.shape[1], dtype=bool)
    rest[sl["phase_sin_cos"]] = False
    np.testing.assert_allclose(mirror(obs[0])[rest], obs[1][rest], atol=2e-3)
    np.testing.assert_allclose(mirror(obs[0])[sl["phase_sin_cos"]], -obs[1][sl["phase_sin_cos"]], atol=1e-6)
    np.testing.assert_allclose(critic_mirror(critic[0]), critic[1], atol=2e-3)
    # the pair is not its own mirror in any of the blocks that flip
    for block in ("ball_pos_history", "robot_pos_history", "heading_sin_cos", "ball_command",
                  "ball_command_heading_frame"):
        assert np.abs(obs[0, sl[block]] - obs[1, sl[block]]).max() > 0.1, block
    for block in ("attitude_rpy", "base_ang_vel"):
        assert np.abs(obs[0, sl[block]] - obs[1, sl[block]]).max() > 0.1, block
    csl = env.critic_layout.slices()
    for block in ("ball_vel_heading_frame", "base_vel_heading_frame", "ball_true_pos_heading_frame"):
        assert np.abs(critic[0, csl[block]] - critic[1, csl[block]]).max() > 0.1, block


def test_dribble_mirror_refuses_asymmetric_command_angles(dribble_spec):
    task = dribble_spec.stage.task.model_copy(update={"angle_rad": rng(-1.0, 2.0)})
    with pytest.raises(NotImplementedInHilma, match="angles symmetric"):
        planner_obs_mirror(task, dribble_spec.stage.observation)


def test_ppo_mirror_augmentation_appends_each_groups_mirror_after_the_originals():
    from tensordict import TensorDict

    from hilma.learn.augment import ppo_mirror_augmentation

    negate_y = lambda x: x * torch.tensor([1.0, -1.0])  # noqa: E731
    swap = lambda a: a.flip(-1)  # noqa: E731
    augment = ppo_mirror_augmentation({"policy": negate_y, "privileged": lambda x: -x}, swap)
    obs = TensorDict({"policy": torch.tensor([[1.0, 2.0], [3.0, 4.0]]), "privileged": torch.tensor([[5.0], [6.0]])},
                     batch_size=[2])
    actions = torch.tensor([[1.0, 0.0, 2.0], [0.0, 3.0, 4.0]])
    out_obs, out_actions = augment(env=None, obs=obs, actions=actions)
    assert out_obs.batch_size[0] == 4
    torch.testing.assert_close(out_obs["policy"], torch.tensor([[1.0, 2.0], [3.0, 4.0], [1.0, -2.0], [3.0, -4.0]]))
    torch.testing.assert_close(out_obs["privileged"], torch.tensor([[5.0], [6.0], [-5.0], [-6.0]]))
    torch.testing.assert_close(out_actions, torch.cat([actions, actions.flip(-1)]))
    assert augment(obs=None, actions=actions)[0] is None and augment(obs=obs, actions=None)[1] is None
    with pytest.raises(ValueError, match="no mirror for observation group"):
        ppo_mirror_augmentation({"policy": negate_y}, swap)(obs=obs, actions=None)


def test_symmetry_spec_fields_and_where_they_are_refused():
    from conftest import SPECS
    from hilma.compile import compile_experiment
    from hilma.errors import HilmaUserError
    from hilma.spec.algorithm import PPOSpec, SymmetrySpec
    from hilma.spec.catalog import load_experiment

    assert "symmetry" not in PPOSpec().model_dump()  # None: earlier hashes hold
    with pytest.raises(ValueError, match="neither"):
        SymmetrySpec()
    exp, suites = load_experiment(SPECS / "dribble.yaml", [
        "stages.dribble_planner.algorithm.symmetry={mirror_loss_coef: 1.0}", "gait.vy_m_s={low: -0.2, high: 0.3}"])
    with pytest.raises(HilmaUserError, match="dribble_planner.algorithm.symmetry: .*symmetric"):
        compile_experiment(exp, suites)
    with pytest.raises(HilmaUserError, match="algorithm.symmetry.*PPO planners"):
        load_experiment(SPECS / "controller" / "go1_trot.yaml",
                        ["stages.controller.algorithm.symmetry={data_augmentation: true}"])
    with pytest.raises(HilmaUserError, match="algorithm.symmetry.*PPO planners"):
        load_experiment(SPECS / "table1.yaml",
                        ["stages.reward_shaping.algorithm.symmetry={data_augmentation: true}"])
    exp, suites = load_experiment(SPECS / "stepostone.yaml",
                                  ["stages.stepostone_planner.algorithm.symmetry={data_augmentation: true}"])
    with pytest.raises(HilmaUserError, match="stepostone_planner.algorithm.symmetry: no left-right mirror of "
                                             "stepostone observations"):
        compile_experiment(exp, suites)
