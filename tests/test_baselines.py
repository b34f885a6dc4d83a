"""The Table I baselines: their reward terms on hand-built states, the heuristic command, AMP's discriminator
loss and style reward on fixed inputs, the CPG + IK motion clips, the env's observation layout and protocol
interface, the registry and the evaluation dispatch, and a --smoke run of specs/table1.yaml."""

from __future__ import annotations

import json
import math
import time

import mujoco
import numpy as np
import pytest
import torch

from conftest import SPECS, hilma
from hilma.compile import compile_experiment, spaces
from hilma.envs import baseline_terms as bt
from hilma.envs import navload_terms
from hilma.envs.baseline_navload import make_baseline_env, make_baseline_protocol_env, quat_rotate_inverse
from hilma.envs.navload import Episode, NavLoadDomain
from hilma.errors import NotImplementedInHilma
from hilma.eval.baseline import evaluate_navload_policy
from hilma.gait.cpg import gait_phase, nominal_foot_targets
from hilma.gait.go1 import NEUTRAL_FOOT_XY
from hilma.gait.kinematics import foot_positions_base, footprint_to_base, joint_targets_from_feet
from hilma.learn.amp import (AMPDiscriminator, cpg_reference_clips, expert_input, gradient_penalty, lerp_reward,
                             load_expert_transitions, load_motions, lsgan_loss, style_reward, write_motions)
from hilma.registry import BASELINES, PlannerTask, baseline_entry
from hilma.spec.algorithm import AMPSpec, MotionTrackingSpec, RewardShapingSpec, TowardLoadCommand
from hilma.spec.catalog import load_experiment
from hilma.spec.experiment import BaselineStage, Experiment, MotionDatasetStage
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.suite import NavLoadSuite
from hilma.spec.tasks.navload import NavLoadTask
from hilma.store import JobResult

N = 2
Q0 = np.array([0.0, 0.9, -1.8] * 4)
RANGE = np.array([[-0.863, 0.863], [-0.686, 4.501], [-2.818, -0.888]] * 4)


def state(**over) -> bt.BaselineState:
    """Two envs standing still in the default pose, level, at 0.3 m, commanded 0: every field overridable."""
    z3, z12 = np.zeros((N, 3)), np.zeros((N, 12))
    fields = dict(foot_pos_fp=np.zeros((N, 4, 3)), foot_target_fp=np.zeros((N, 4, 3)),
                  is_swing=np.zeros((N, 4), bool), rpy=z3.copy(), ang_vel_body=z3.copy(), lin_vel_yaw=z3.copy(),
                  base_height=np.full(N, 0.3), command=z3.copy(), yaw_error=np.zeros(N), action=z12.copy(),
                  last_action=z12.copy(), torque=z12.copy(), trunk_contact=np.zeros(N, bool),
                  load_goal_dist=np.ones(N), prev_load_goal_dist=np.ones(N), robot_load_dist=np.ones(N),
                  joint_pos=np.tile(Q0, (N, 1)), joint_vel=z12.copy(), joint_acc=z12.copy(), default_joint_pos=Q0,
                  joint_range=RANGE, projected_gravity=np.tile([0.0, 0.0, -1.0], (N, 1)),
                  feet_first_contact=np.zeros((N, 4), bool), feet_air_time=np.zeros((N, 4)),
                  leg_collisions=np.zeros((N, 8), bool))
    fields.update(over)
    return bt.BaselineState(**fields)


def term(name, s, **params):
    return bt.REWARD_TERMS[name](s, **params)


# ---------------------------------------------------------------- legged_gym's terms on hand-built states


def test_velocity_tracking_terms():
    s = state(command=np.array([[0.5, 0.0, 0.2], [0.5, 0.0, 0.2]]),
              lin_vel_yaw=np.array([[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]]), ang_vel_body=np.array([[0, 0, 0.2], [0, 0, 0.7]]))
    np.testing.assert_allclose(term("tracking_lin_vel", s, sigma_m2_s2=0.25), [1.0, math.exp(-0.5 / 0.25)])
    np.testing.assert_allclose(term("tracking_ang_vel", s, sigma_rad2_s2=0.25), [1.0, math.exp(-0.25 / 0.25)])


def test_base_penalties():
    s = state(lin_vel_yaw=np.array([[0, 0, 0.3], [0, 0, -2.0]]), ang_vel_body=np.array([[1.0, 2.0, 5.0], [0, 0, 0]]),
              projected_gravity=bt.projected_gravity(np.array([[0.1, 0.0, 1.0], [0.0, 0.2, 0.0]])),
              base_height=np.array([0.25, 0.15]))
    np.testing.assert_allclose(term("lin_vel_z", s), [0.09, 4.0])
    np.testing.assert_allclose(term("ang_vel_xy", s), [5.0, 0.0])
    np.testing.assert_allclose(term("orientation", s), [math.sin(0.1) ** 2, math.sin(0.2) ** 2])
    np.testing.assert_allclose(term("base_height", s, target_m=0.25), [0.0, 0.01])


def test_projected_gravity_is_the_base_frame_gravity():
    rpy = np.array([[0.3, -0.2, 1.1]])
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, rpy[0], "XYZ")  # intrinsic x-y-z = extrinsic z-y-x (ZYX Euler)
    np.testing.assert_allclose(bt.projected_gravity(rpy)[0], quat_rotate_inverse(quat[None], np.array([[0, 0, -1.0]]))[0],
                               atol=1e-12)
    frame = np.zeros(9)
    mujoco.mju_quat2Mat(frame, quat)
    v = np.array([[0.4, -1.0, 2.0]])
    np.testing.assert_allclose(quat_rotate_inverse(quat[None], v)[0], frame.reshape(3, 3).T @ v[0], atol=1e-12)


def test_joint_terms():
    dq = np.zeros((N, 12))
    dq[0, :2] = (1.0, 2.0)
    acc = np.zeros((N, 12))
    acc[1, 5] = 10.0
    tau = np.zeros((N, 12))
    tau[0, 0], tau[1, 11] = 3.0, -4.0
    a, a_prev = np.zeros((N, 12)), np.zeros((N, 12))
    a[0, 3] = 0.5
    s = state(joint_vel=dq, joint_acc=acc, torque=tau, action=a, last_action=a_prev)
    np.testing.assert_allclose(term("dof_vel", s), [5.0, 0.0])
    np.testing.assert_allclose(term("dof_acc", s), [0.0, 100.0])
    np.testing.assert_allclose(term("torques", s), [9.0, 16.0])
    np.testing.assert_allclose(term("action_rate", s), [0.25, 0.0])


def test_feet_air_time_pays_at_touchdown_only_while_commanded():
    first = np.array([[True, False, False, True], [True, False, False, False]])
    air = np.array([[0.3, 0.0, 0.0, 0.6], [0.7, 0.0, 0.0, 0.0]])
    cmd = np.array([[0.5, 0.0, 0.0], [0.05, 0.05, 0.0]])  # env 1: |cmd_xy| = 0.07 <= 0.1
    s = state(feet_first_contact=first, feet_air_time=air, command=cmd)
    np.testing.assert_allclose(term("feet_air_time", s, target_s=0.5, min_command_m_s=0.1), [(0.3 - 0.5) + (0.6 - 0.5), 0.0])


def test_collision_stand_still_and_soft_limits():
    legs = np.zeros((N, 8), bool)
    legs[0, [1, 3, 6]] = True
    q = np.tile(Q0, (N, 1))
    q[0, 0] = 0.1  # |q - q0| = 0.1
    q[1, 2] = -2.8  # calf: soft range 0.9 x [-2.818, -0.888] = [-2.7215, -0.9845]: 0.0785 past it
    s = state(leg_collisions=legs, joint_pos=q, command=np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(term("collision", s), [3.0, 0.0])
    np.testing.assert_allclose(term("stand_still", s, min_command_m_s=0.1), [0.1, 0.0])
    np.testing.assert_allclose(term("dof_pos_limits", s, soft_ratio=0.9), [0.0, 0.0785], atol=1e-12)
    np.testing.assert_allclose(term("dof_pos_limits", s, soft_ratio=1.0), [0.0, 0.0])


def test_motion_tracking_and_task_terms_are_the_controllers_and_navloads():
    feet = np.zeros((N, 4, 3))
    target = feet.copy()
    target[1, :, 0] = 0.1
    s = state(foot_pos_fp=feet, foot_target_fp=target, load_goal_dist=np.array([0.5, 0.2]),
              prev_load_goal_dist=np.array([0.6, 0.1]), robot_load_dist=np.array([0.4, 1.0]))
    np.testing.assert_allclose(term("foot_tracking", s, sigma_per_m=15.0), [1.0, math.exp(-1.5)])
    task = bt.TASK_TERMS
    assert task is navload_terms.REWARD_TERMS
    np.testing.assert_allclose(task["move_load"](s), [0.1, -0.1])
    np.testing.assert_allclose(task["close_load"](s, sigma_per_m=1.0), np.exp([-0.4, -1.0]))
    np.testing.assert_allclose(task["near_goal"](s, sigma_m=0.2), np.exp([-6.25, -1.0]))


def test_task_weights_per_second_as_the_planner():
    assert bt.task_weight_scale("move_load", 0.02, 0.25) == 1.0  # telescopes: same sum at any rate
    assert bt.task_weight_scale("close_load", 0.02, 0.25) == pytest.approx(0.08)
    assert bt.task_weight_scale("near_goal", 0.02, 0.25) == pytest.approx(0.08)
    assert bt.task_weight_scale("approach_load", 0.02, 0.25) == 1.0  # a potential difference telescopes
    assert bt.task_weight_scale("rest_at_goal", 0.02, 0.25) == 1.0  # paid once an episode


def test_default_reward_sets_and_spec_checks():
    lg = RewardShapingSpec().rewards
    assert lg["tracking_lin_vel"].weight == pytest.approx(0.02) and lg["torques"].weight == pytest.approx(-4e-6)
    assert lg["dof_acc"].weight == pytest.approx(-5e-9) and lg["collision"].weight == pytest.approx(-0.02)
    assert lg["orientation"].weight == 0.0 and lg["feet_air_time"].params == {"target_s": 0.5, "min_command_m_s": 0.1}
    assert set(AMPSpec().rewards) == {"tracking_lin_vel", "tracking_ang_vel"}
    assert AMPSpec().rewards["tracking_lin_vel"].weight == 1.5
    mt = MotionTrackingSpec().rewards
    assert mt["foot_tracking"].params == {"sigma_per_m": 15.0} and "tracking_lin_vel" not in mt
    over = RewardShapingSpec(rewards={"orientation": {"weight": -0.1}}).rewards
    assert over["orientation"].weight == -0.1 and over["torques"].weight == lg["torques"].weight
    with pytest.raises(ValueError, match="feet_air_tim: unknown reward term"):
        RewardShapingSpec(rewards={"feet_air_tim": {"weight": 1.0}})
    with pytest.raises(ValueError, match="unknown parameter"):
        RewardShapingSpec(rewards={"base_height": {"weight": -1.0, "params": {"height": 0.3}}})


# ---------------------------------------------------------------- the heuristic command


def command(robot, yaw, load, goal, **over):
    params = {**TowardLoadCommand().model_dump(), **over}
    return bt.toward_load_command(np.atleast_2d(robot).astype(float), np.atleast_1d(float(yaw)),
                                  np.atleast_2d(load).astype(float), np.atleast_2d(goal).astype(float), **params,
                                  low=np.array([-1.0, -0.3, -1.0]), high=np.array([1.0, 0.3, 1.0]))[0]


def test_command_pushes_from_behind_and_stops_at_the_goal():
    # Robot 0.4 m behind the load (the push point), facing the goal 1 m beyond it: push straight at 0.3 m/s.
    np.testing.assert_allclose(command((0.6, 0), 0.0, (1.0, 0), (2.0, 0)), [0.3, 0.0, 0.0], atol=1e-12)
    # Within slow_down_m (0.3) of the goal the push slows linearly: 0.15 m -> half speed.
    np.testing.assert_allclose(command((1.45, 0), 0.0, (1.85, 0), (2.0, 0)), [0.15, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(command((1.6, 0), 0.0, (2.0, 0), (2.0, 0)), [0.0, 0.0, 0.0], atol=1e-6)
    # Facing away from the goal: turn (legged_gym's heading command, clipped to the yaw-rate range).
    np.testing.assert_allclose(command((0.6, 0), np.pi / 2, (1.0, 0), (2.0, 0))[2], -0.5 * np.pi / 2)


def test_command_approaches_the_push_point_and_goes_round_the_load():
    # Far behind: walk at approach speed (0.6 m/s, P-gain capped) toward the push point (0.6, 0).
    np.testing.assert_allclose(command((-2.0, 0), 0.0, (1.0, 0), (2.0, 0)), [0.6, 0.0, 0.0], atol=1e-12)
    # The goal behind the load (the robot is on the goal side): the straight way runs through the load, so it
    # heads for the waypoint 0.6 m beside the load on its own side (+y here, robot slightly left of the line).
    cmd = command((0.0, 0.05), 0.0, (1.0, 0), (0.0, 0))
    assert cmd[1] > 0 and cmd[2] > 0  # left and turning left, toward (1.0, 0.6)
    cmd = command((0.0, -0.05), 0.0, (1.0, 0), (0.0, 0))
    assert cmd[1] < 0 and cmd[2] < 0


# ---------------------------------------------------------------- AMP on fixed inputs


def test_lsgan_loss_and_style_reward_hand_computed():
    d_exp, d_pol = torch.tensor([1.0, 0.0]), torch.tensor([-1.0, 1.0])
    # 0.5 [mean((1-1)^2, (0-1)^2) + mean((-1+1)^2, (1+1)^2)] = 0.5 [0.5 + 2] = 1.25
    assert lsgan_loss(d_exp, d_pol).item() == pytest.approx(1.25)
    d = torch.tensor([1.0, 0.0, 2.0, -1.0, 3.0, -5.0])
    # 2 max(0, 1 - (d-1)^2 / 4): 2, 1.5, 1.5, 0, 0, 0
    np.testing.assert_allclose(style_reward(d, 2.0).numpy(), [2.0, 1.5, 1.5, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(lerp_reward(torch.tensor([2.0]), torch.tensor([1.0]), 0.3).numpy(), [0.7 * 2 + 0.3])


def test_gradient_penalty_hand_computed():
    w = torch.tensor([1.0, 2.0])
    x = torch.tensor([[0.5, -1.0], [3.0, 0.0]])
    xe = expert_input(x)
    assert gradient_penalty(xe @ w, xe, 10.0).item() == pytest.approx(10 * 5.0)  # |w|^2 = 5
    # D = sum(x^2): grad 2x, E|2x|^2 = 4 * mean(1.25, 9) = 20.5
    xe = expert_input(x)
    assert gradient_penalty((xe ** 2).sum(1), xe, 1.0).item() == pytest.approx(20.5)


def test_discriminator_learns_expert_from_policy():
    torch.manual_seed(0)
    disc = AMPDiscriminator(3, (32, 32))
    opt = torch.optim.Adam(disc.parameters(), lr=1e-2)
    expert = (torch.zeros(64, 3), torch.full((64, 3), 0.1))
    policy = (torch.ones(64, 3), torch.full((64, 3), -1.0))
    disc.normalizer.update(torch.cat([expert[0], policy[0]]))
    for _ in range(200):
        x_e, x_p = expert_input(disc.normalized_input(*expert)), disc.normalized_input(*policy)
        d_e = disc.from_normalized(x_e)
        loss = lsgan_loss(d_e, disc.from_normalized(x_p)) + gradient_penalty(d_e, x_e, 0.1)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        assert style_reward(disc(*expert), 2.0).mean() > 1.8 and style_reward(disc(*policy), 2.0).mean() < 0.2


def test_amp_ppo_trains_and_resumes_its_discriminator(tmp_path):
    """AMPPPO inside rsl-rl's runner: one iteration mixes the style reward in and steps the discriminator; a new
    runner loading the checkpoint gets the discriminator and its optimizer back."""
    from hilma.learn.amp import amp_algorithm_cfg
    from hilma.learn.ppo import HilmaOnPolicyRunner, train_config
    from hilma.learn.threads import using_torch_threads

    torch.manual_seed(0)
    alg = AMPSpec(num_steps_per_env=4, num_mini_batches=2, discriminator_hidden=(32, 16))
    spec = baseline_spec(alg)
    robot = RobotSpec()
    clips = cpg_reference_clips(np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.5]]), np.zeros(2), frames=10, frame_dt_s=0.02,
                                period_s=0.5, step_height_m=0.1, stance_z_m=0.02, base_height_m=0.285)
    write_motions(tmp_path / "m.npz", clips, 0.02, spaces.amp_state_layout(robot).names())
    env = make_baseline_env(spec, num_envs=4)
    try:
        def runner():
            cfg = train_config(alg, 1, True)
            cfg["algorithm"].update(amp_algorithm_cfg(alg, tmp_path / "m.npz", env.amp_layout.size, 10_000))
            return HilmaOnPolicyRunner(env, cfg, log_dir=str(tmp_path / "ck"), device="cpu")

        r = runner()
        before = {k: v.clone() for k, v in r.alg.discriminator.state_dict().items()}
        seen_threads = []
        step = r.alg.discriminator_step
        r.alg.discriminator_step = lambda *a: (seen_threads.append(torch.get_num_threads()), step(*a))[1]
        with using_torch_threads(1):  # the rollout's count, so that the update's 2 must come from update_threads
            r.learn(1)
            threads_after = torch.get_num_threads()
        # the update ran on update_threads (AMPSpec's 2), and the rollout's count is restored after it
        assert seen_threads == [2] * alg.num_learning_epochs * alg.num_mini_batches
        assert threads_after == 1
        assert r.alg.replay.size == 16  # 4 envs x 4 steps of policy transitions
        after = r.alg.discriminator.state_dict()
        assert any(not torch.equal(before[k], after[k]) for k in before)
        last = r.logger.writer.last
        assert last["Loss/amp_style_reward"] >= 0 and "Loss/amp_grad_pen" in last
        r2 = runner()
        r2.load(str(tmp_path / "ck" / "model_0.pt"))
        for k, v in after.items():
            assert torch.equal(r2.alg.discriminator.state_dict()[k], v)
        assert r2.current_learning_iteration == 1
    finally:
        env.close()


# ---------------------------------------------------------------- the motion dataset against the CPG/IK reference


def test_motion_clips_are_the_cpg_ik_reference(tmp_path):
    robot, dt, period = RobotSpec(), 0.02, 0.5
    cmds = np.array([[0.5, 0.0, 0.0], [-0.3, 0.2, 0.8], [0.0, 0.0, 0.0]])
    phase0 = np.array([0.0, 0.13, 0.4])
    clips = cpg_reference_clips(cmds, phase0, frames=26, frame_dt_s=dt, period_s=period, step_height_m=0.1,
                                stance_z_m=robot.foot_radius_m, base_height_m=robot.nominal_base_height_m)
    states = clips["states"]
    assert states.shape == (3, 26, spaces.amp_state_layout(robot).size) == (3, 26, 43)
    sl = spaces.amp_state_layout(robot).slices()
    for i in range(3):
        for k in (0, 7, 25):
            phi = gait_phase(np.array([phase0[i] + k * dt]), period)
            feet_fp, _, _ = nominal_foot_targets(phi, cmds[i:i + 1], period_s=period, step_height_m=0.1,
                                                 stance_z_m=robot.foot_radius_m, neutral_xy=NEUTRAL_FOOT_XY)
            feet_base = footprint_to_base(feet_fp, np.array([robot.nominal_base_height_m]))
            q = joint_targets_from_feet(feet_base)[0]
            s = states[i, k]
            np.testing.assert_allclose(s[sl["joint_pos"]], q, atol=1e-6)
            # the foot positions are FK of those joints, which put the feet on the CPG targets
            np.testing.assert_allclose(s[sl["foot_pos_base"]], feet_base[0].ravel(), atol=1e-6)
            np.testing.assert_allclose(foot_positions_base(q[None])[0].ravel(), feet_base[0].ravel(), atol=1e-9)
            np.testing.assert_allclose(s[sl["base_lin_vel_base"]], [cmds[i, 0], cmds[i, 1], 0.0], atol=1e-7)
            np.testing.assert_allclose(s[sl["base_ang_vel_base"]], [0.0, 0.0, cmds[i, 2]], atol=1e-7)
            assert s[sl["base_height"]][0] == pytest.approx(robot.nominal_base_height_m)
        q = clips["joint_pos"][i]
        np.testing.assert_allclose(states[i, 10, sl["joint_vel"]], (q[11] - q[9]) / (2 * dt), atol=1e-5)
    # in place: the stance feet stay under the hips, the swing feet lift to the apex
    assert np.all(np.abs(clips["foot_targets_footprint"][2, :, :, :2] - NEUTRAL_FOOT_XY) < 1e-9)
    assert clips["foot_targets_footprint"][2, :, :, 2].max() == pytest.approx(robot.foot_radius_m + 0.1, abs=2e-3)
    # the artifact: plain arrays, expert transitions are consecutive frames of one clip
    path = tmp_path / "motions.npz"
    write_motions(path, clips, dt, spaces.amp_state_layout(robot).names())
    assert load_motions(path)["frame_dt_s"] == dt
    s, s_next = load_expert_transitions(path, 43)
    assert s.shape == (3 * 25, 43)
    np.testing.assert_allclose(s[25].numpy(), states[1, 0])
    np.testing.assert_allclose(s_next[25].numpy(), states[1, 1])


# ---------------------------------------------------------------- the env


def baseline_spec(algorithm, name="b", **stage):
    stages = [BaselineStage(name=name, algorithm=algorithm, **stage)] if not isinstance(algorithm, AMPSpec) else [
        MotionDatasetStage(name="m"), BaselineStage(name=name, algorithm=algorithm, motion_dataset="m", **stage)]
    return compile_experiment(Experiment(name="t", stages=tuple(stages)), {}).job(name).spec


def test_observation_layout_and_order():
    for alg in (RewardShapingSpec(), MotionTrackingSpec()):
        spec = baseline_spec(alg)
        env = make_baseline_env(spec, num_envs=2)
        try:
            obs = env.get_observations()
            lay = env.obs_layout
            assert obs["policy"].shape == (2, lay.size)
            names = [b for b, _ in lay.blocks]
            task_blocks = [b for b, _ in NavLoadTask().observation_blocks()]
            assert names[:len(task_blocks)] == task_blocks
            assert ("command" in names) == ("phase_sin_cos" in names) == isinstance(alg, MotionTrackingSpec)
            assert "bezier_params" not in names
            sl = lay.slices()
            o = obs["policy"].numpy()
            np.testing.assert_allclose(o[:, sl["robot_pose"]][:, :2], env.robot_xy(), atol=1e-6)
            np.testing.assert_allclose(o[:, sl["goal_pos"]], env.goal, atol=1e-6)
            np.testing.assert_allclose(o[:, sl["load_pos"]], env.load_xy(), atol=1e-6)
            assert obs["privileged"].shape == (2, spaces.baseline_privileged_layout(RobotSpec()).size)
            if isinstance(alg, MotionTrackingSpec):
                np.testing.assert_allclose(o[:, sl["command"]], env.command, atol=1e-6)
                assert np.all(env.bezier_pairs == 0)  # the nominal CPG reference only
        finally:
            env.close()


def test_env_reward_is_the_weighted_terms():
    """One step with a single locomotion term and a single task term: reward = w1 term1 + w2 scale term2."""
    alg = RewardShapingSpec(rewards={k: {"weight": 0.0} for k in RewardShapingSpec().rewards} |
                            {"dof_vel": {"weight": -0.5}})
    task = NavLoadTask(rewards={"move_load": {"weight": 0.0}, "close_load": {"weight": 0.5}})
    env = make_baseline_env(baseline_spec(alg, task=task), num_envs=3)
    try:
        robot_load = np.linalg.norm(env.load_xy() - env.robot_xy(), axis=1)
        _, reward, done, _ = env.step(torch.full((3, 12), 0.5))
        expected = -0.5 * np.sum(env.dq ** 2, axis=1) + 0.5 * 0.08 * np.exp(
            -np.linalg.norm(env.load_xy() - env.robot_xy(), axis=1))
        assert not done.any()
        np.testing.assert_allclose(reward.numpy(), expected, rtol=1e-5)
        assert robot_load.min() > 0.5  # NavLoad's starts: the robot 1 m behind the load
    finally:
        env.close()


NO_LOCO = RewardShapingSpec(rewards={k: {"weight": 0.0} for k in RewardShapingSpec().rewards})


def test_env_pays_approach_load_unscaled_from_the_last_step():
    task = NavLoadTask(rewards={"move_load": {"weight": 0.0}, "close_load": {"weight": 0.0},
                                "approach_load": {"weight": 5.0, "params": {"sigma_per_m": 1.0}}})
    env = make_baseline_env(baseline_spec(NO_LOCO, task=task), num_envs=3)
    try:
        for _ in range(3):
            before = env.robot_load_dist()
            _, reward, done, _ = env.step(torch.full((3, 12), 0.3))
            assert not done.any()
            np.testing.assert_allclose(reward.numpy(), 5.0 * (np.exp(-env.robot_load_dist()) - np.exp(-before)),
                                       rtol=1e-5, atol=1e-7)
        assert np.abs(reward.numpy()).max() > 0  # the robots moved
    finally:
        env.close()


def test_training_env_ends_at_rest_in_the_disc_and_pays_rest_at_goal():
    """end_at_rest in training, as NavLoadEnv's: the load starts on the goal of env 0, so once it has rested 1 s
    that episode ends (terminated, not a timeout) and rest_at_goal pays there once; env 1's goal is far."""
    task = NavLoadTask(end_at_rest=True, rewards={"move_load": {"weight": 0.0}, "close_load": {"weight": 0.0},
                                                  "rest_at_goal": {"weight": 10.0, "params": {"sigma_m": 0.2}}})
    eps = [Episode((0.0, 0.0, 0.0), (1.0, 0.0), (1.0, 0.0)), Episode((0.0, 0.0, 0.0), (1.0, 0.0), (3.0, 0.0))]
    env = make_baseline_env(baseline_spec(NO_LOCO, task=task), num_envs=2, episodes=eps)
    try:
        rewards, ends = [], []
        for k in range(75):
            _, reward, done, extras = env.step(torch.zeros((2, 12)))
            rewards.append(reward.numpy().copy())
            if done.any():
                ends.append((k, done.numpy().copy(), extras["time_outs"].numpy().copy(), extras["log"]))
        rewards = np.array(rewards)
        assert len(ends) == 1, ends
        k, done, time_outs, log = ends[0]
        assert done.tolist() == [1, 0] and not time_outs.any()
        assert 1.0 <= (k + 1) * env.dt < 1.1  # at rest for REST_S from the first step
        assert rewards[k, 0] == pytest.approx(10.0, abs=0.2) and np.count_nonzero(rewards[:, 0]) == 1
        assert np.all(rewards[:, 1] == 0)
        assert float(log["Episode_Termination/at_rest_in_disc"]) == 1.0
    finally:
        env.close()


def test_baseline_env_state_resumes_exactly():
    """A checkpointed baseline env goes on as the original: goals, distances, contact memory, reward sums, the
    attempts and the episode starts' stream come back (an env of another seed, restored, steps identically)."""
    task = NavLoadTask(end_at_rest=True, episode_length_s=1.0,  # 50 steps: episodes end after the restore
                       rewards={"rest_at_goal": {"weight": 10.0, "params": {"sigma_m": 0.2}},
                                "approach_load": {"weight": 5.0, "params": {"sigma_per_m": 1.0}}})
    rng = np.random.default_rng(0)
    a = make_baseline_env(baseline_spec(RewardShapingSpec(), task=task), num_envs=4)
    b = make_baseline_env(baseline_spec(RewardShapingSpec(), task=task, seed=5), num_envs=4)
    try:
        assert not np.array_equal(a.goal, b.goal)
        for _ in range(30):
            a.step(torch.as_tensor(rng.normal(size=(4, 12)), dtype=torch.float32))
        b.load_state_dict(a.state_dict())
        ends = 0
        for _ in range(40):
            act = torch.as_tensor(rng.normal(size=(4, 12)), dtype=torch.float32)
            oa, ra, da, ea = a.step(act)
            ob, rb, db, eb = b.step(act)
            for key in ("policy", "privileged"):
                assert torch.equal(oa[key], ob[key])
            assert torch.equal(ra, rb) and torch.equal(da, db)
            assert {k: float(v) for k, v in ea["log"].items()} == {k: float(v) for k, v in eb["log"].items()}
            ends += int(da.sum())
        assert ends > 0  # episodes ended and the next starts came from the same stream
        np.testing.assert_array_equal(a.goal, b.goal)
    finally:
        a.close(), b.close()


def test_leg_contact_sensors_see_a_leg_on_the_floor():
    from hilma.sim.scene import LEG_CONTACT_SUFFIX, build_scene

    m = build_scene(RobotSpec(), SimSpec(), leg_floor_contacts=True)
    names = [m.sensor(i).name for i in range(m.nsensor) if m.sensor(i).name.endswith(LEG_CONTACT_SUFFIX)]
    assert names == [f"{leg}_{part}_geom{LEG_CONTACT_SUFFIX}" for leg in ("FL", "FR", "RL", "RR")
                     for part in ("thigh", "calf")]
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    read = lambda n: d.sensordata[m.sensor(n).adr[0]]  # noqa: E731
    assert all(read(n) == 0 for n in names)  # standing: only the feet touch
    d.qpos[2] = 0.03  # the trunk on the ground: thighs and calves too
    mujoco.mj_forward(m, d)
    assert sum(read(n) > 0 for n in names) >= 4


def test_protocol_env_ends_an_attempt_at_rest_in_the_disc():
    """The load starts on the goal: it has entered at the first step and, at rest for rest_s, the attempt ends."""
    spec = baseline_spec(RewardShapingSpec())
    suite = NavLoadSuite(name="x")
    dom = NavLoadDomain.named("train", spec, spec.stage.task)
    eps = [Episode((0.0, 0.0, 0.0), (1.0, 0.0), (1.0, 0.0)), Episode((0.0, 0.0, 0.0), (1.0, 0.0), (3.0, 0.0))]
    env = make_baseline_protocol_env(spec, dom, episodes=eps, num_envs=2, end_at_rest=True, episode_length_s=2.0,
                                     success_radius_m=0.6, rest_speed_m_s=suite.rest_speed_m_s, rest_s=0.5)
    try:
        obs = env.reset()
        np.testing.assert_allclose(env.ctrl.goal, [[1.0, 0.0], [3.0, 0.0]])
        ends = {}
        for k in range(120):
            obs, _, term_, trunc, info = env.step(np.zeros((2, 12), dtype=np.float32))
            for i in np.nonzero(term_ | trunc)[0]:
                ends.setdefault(int(i), (k, bool(term_[i]), {key: info[key][i] for key in
                                                             ("entered", "at_rest", "entry_time_s", "fell")}))
            if len(ends) == 2:
                break
        assert obs.shape == (2, env.obs_dim)
        k0, terminated0, info0 = ends[0]
        assert terminated0 and info0["entered"] and info0["at_rest"] and not info0["fell"]
        assert info0["entry_time_s"] == pytest.approx(0.02) and 0.5 <= (k0 + 1) * 0.02 < 1.0
        k1, terminated1, info1 = ends[1]
        assert not terminated1 and not info1["entered"] and k1 + 1 == 100  # the timeout (2 s)
    finally:
        env.close()


# ---------------------------------------------------------------- registry, specs, dispatch


def test_registry_keeps_baselines_out_of_the_planner_union():
    assert set(BASELINES) == {"reward_shaping", "amp", "motion_tracking"}
    assert baseline_entry("amp").needs_motion_data and baseline_entry("amp").terms() is bt
    assert baseline_entry("amp").unsupported("dribble") and baseline_entry("amp").unsupported("navload") is None
    from pydantic import TypeAdapter
    with pytest.raises(Exception):
        TypeAdapter(PlannerTask).validate_python({"kind": "reward_shaping"})
    with pytest.raises(ValueError, match="needs motion_dataset"):
        BaselineStage(name="a", algorithm=AMPSpec())
    with pytest.raises(ValueError, match="only used by the amp"):
        BaselineStage(name="a", algorithm=RewardShapingSpec(), motion_dataset="m")
    with pytest.raises(ValueError, match="a planner observation; the baselines do not take it"):
        BaselineStage(name="a", algorithm=RewardShapingSpec(), task=NavLoadTask(load_history_steps=2))
    with pytest.raises(ValueError, match="the baselines' does not draw it"):
        BaselineStage(name="a", algorithm=RewardShapingSpec(),
                      task=NavLoadTask(load_floor_friction={"low": 0.3, "high": 0.9}))


def test_table1_spec_budgets_and_cached_hilma_jobs():
    exp, suites = load_experiment(SPECS / "table1.yaml")
    base, _ = load_experiment(SPECS / "navload_rlpd.yaml")
    g, gb = compile_experiment(exp, suites), compile_experiment(base, _)
    for job in gb.jobs:  # HiLMa-Res's jobs are navload_rlpd's: the same hashes
        assert g.job(job.name).hash == job.hash
    hilma_samples = 256 * 24 * 5000 + 32 * 14000
    for name in ("reward_shaping", "amp", "motion_tracking"):
        assert exp.stage(name).task == base.stage("base_planner").task  # rewarded for the same thing
        b = exp.stage(name).budget
        assert b.num_envs * exp.stage(name).algorithm.num_steps_per_env * b.iterations >= hilma_samples
    t = exp.stage("table1")
    assert t.policies == ("base_planner", "reward_shaping", "amp", "motion_tracking", "rlpd_planner")
    assert t.domains == ("train", "gazebo-like", "gazebo-like-24", "real-like")


def test_evaluate_dispatch_rejects_other_kinds():
    res = JobResult(job="c", kind="train_controller", hash="x", status="completed", dir="/nonexistent")
    with pytest.raises(NotImplementedInHilma, match="planners and baselines only"):
        evaluate_navload_policy(res, None, NavLoadSuite(name="x"), "train", "c")


# ---------------------------------------------------------------- the whole graph, smoke budgets


def test_table1_smoke_run(tmp_path):
    """About 2 minutes on the 2-core machine (122 s measured beside another training): not marked slow."""
    art = tmp_path / "art"
    t0 = time.time()
    out = hilma("run", SPECS / "table1.yaml", "--smoke", "--artifacts", art, timeout=1200)
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ("reward_shaping", "amp", "motion_tracking"):  # each job's checkpoint line reaches the console
        assert f"[{name}] it 2/2  " in out.stdout, out.stdout[-3000:]
    graph = json.loads((art / "experiments" / "table1" / "graph.json").read_text())
    jobs = {j["name"]: j["hash"] for j in graph["jobs"]}
    table = (art / "jobs" / jobs["table1"] / "table.csv").read_text().splitlines()
    assert table[0] == ("method,train_success,train_avg_time_s,gazebo-like_success,gazebo-like_avg_time_s,"
                        "gazebo-like-24_success,gazebo-like-24_avg_time_s,real-like_success,real-like_avg_time_s")
    assert [row.split(",")[0] for row in table[1:]] == ["base_planner", "reward_shaping", "amp", "motion_tracking",
                                                        "rlpd_planner"]
    md = (art / "jobs" / jobs["table1"] / "table.md").read_text()
    sim, target = md.split("### Target domain `real-like`")
    assert sim.startswith("### Sim-to-sim") and sim.count("| AMP (`amp`) | gazebo-like") == 2  # 8 and 24 attempts
    assert "| HiLMa-Res + RLPD (`rlpd_planner`) | real-like |" in target and "rlpd_planner" not in sim
    motions = json.loads((art / "jobs" / jobs["motion_dataset"] / "result.json").read_text())
    assert motions["motions_sha256"] and (art / "jobs" / jobs["motion_dataset"] / "motions.npz").exists()
    for name in ("reward_shaping", "amp", "motion_tracking"):
        res = json.loads((art / "jobs" / jobs[name] / "result.json").read_text())
        assert res["iterations"] == 2 and res["method"] == name
        assert (art / "jobs" / jobs[name] / "policy" / "policy.onnx").exists()
    amp = json.loads((art / "jobs" / jobs["amp"] / "result.json").read_text())
    assert "Loss/amp_style_reward" in amp["train_metrics"]
    ev = hilma("eval", "--suite", "gazebo-like", "--artifacts", art, "--smoke", "--json",
               "--policy", str(art / "jobs" / jobs["motion_tracking"]))
    assert ev.returncode == 0, ev.stderr[-2000:]
    assert [r["method"] for r in json.loads(ev.stdout)["results"]] == ["motion_tracking"]
    print(f"table1 smoke run: {time.time() - t0:.0f} s")
