"""The Dribble task: the ball's drag against its formula (and MuJoCo stepping it every physics step), the planner
observation's layout and history order, the reward terms on hand-built states, the tracking and U-turn measures on
synthetic episodes, the env's perturbations and exact state round trip, the registry and the spec's compilation."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from conftest import SPECS, hilma, others_unshifted_by_restarts
from hilma.compile import compile_experiment, spaces
from hilma.envs import dribble_terms as dt
from hilma.envs.dribble import DribbleDomain, DribbleEpisode, make_dribble_env
from hilma.envs.frames import quat_to_rpy, rotate_yaw
from hilma.eval.dribble import (pooled_walk_offset, summarize_tracking, summarize_uturn, tracking_measures,
                                uturn_measures, walk_offset)
from hilma.eval.policy_ref import load_controller
from hilma.registry import planner_task_for_suite, task_entry
from hilma.sim.batch import BatchedSim
from hilma.sim.drag import PlanarDrag, planar_drag_force
from hilma.spec.catalog import load_experiment
from hilma.spec.suite import DribbleTrackingSuite, DribbleUTurnSuite
from hilma.spec.tasks.dribble import DribbleTask
from hilma.store import pretrained_dir

# ---------------------------------------------------------------- drag


def test_drag_is_minus_c_v_abs_v_on_x_and_y():
    v = np.array([[1.0, -2.0], [0.0, 0.5], [-0.3, 0.0]])
    c = np.array([0.5, 0.1, 0.8])
    np.testing.assert_allclose(planar_drag_force(v, c), [[-0.5, 2.0], [0.0, -0.025], [0.8 * 0.09, 0.0]])


BALL_XML = """<mujoco><option timestep="0.005" gravity="0 0 0"/><worldbody>
<body name="ball" pos="0 0 1"><freejoint name="ball_root"/><geom type="sphere" size="0.1" mass="0.2"/></body>
</worldbody></mujoco>"""


def _free_ball(n: int, v0: np.ndarray, c: np.ndarray) -> tuple[BatchedSim, PlanarDrag]:
    model = mujoco.MjModel.from_xml_string(BALL_XML)
    sim = BatchedSim(model, n, threads=1)
    qpos = np.tile(model.qpos0, (n, 1))
    qvel = np.zeros((n, model.nv))
    qvel[:, :2] = v0
    sim.reset(None, qpos, qvel)
    drag = PlanarDrag(model.body("ball").id, 0, n)
    drag.coefficient[:] = c
    sim.set_substep_force(drag)
    return sim, drag


def test_drag_acts_at_every_physics_step():
    """A free ball (no gravity, no contact) under the drag, stepped 4 physics steps per call, is MuJoCo's mj_step
    with xfrc_applied = -c v|v| written before each step, and follows the drag's analytic law."""
    v0, c = np.array([[1.0, -2.0], [0.5, 0.25]]), np.array([0.4, 0.8])
    sim, _ = _free_ball(2, v0, c)
    for _ in range(50):
        sim.step(np.zeros((2, 0)), 4)
    model = mujoco.MjModel.from_xml_string(BALL_XML)
    for i in range(2):
        d = mujoco.MjData(model)
        d.qvel[:2] = v0[i]
        for _ in range(200):
            d.xfrc_applied[1, :2] = planar_drag_force(d.qvel[None, :2], c[i:i + 1])[0]
            mujoco.mj_step(model, d)
        np.testing.assert_allclose(sim.qvel[i], d.qvel, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(sim.qpos[i], d.qpos, rtol=1e-12, atol=1e-15)
    # m dv/dt = -c v|v| per axis: |v(t)| = |v0| / (1 + c |v0| t / m), here after 1 s (Euler at 5 ms: within 1%)
    expected = v0 / (1 + c[:, None] * np.abs(v0) * 1.0 / 0.2)
    np.testing.assert_allclose(sim.qvel[:, :2], expected, rtol=1e-2)
    # one call of 4 physics steps is 4 calls of one
    a, _ = _free_ball(2, v0, c)
    b, _ = _free_ball(2, v0, c)
    a.step(np.zeros((2, 0)), 4)
    for _ in range(4):
        b.step(np.zeros((2, 0)), 1)
    np.testing.assert_array_equal(a.state, b.state)


# ---------------------------------------------------------------- the env


@pytest.fixture(scope="module")
def planner_spec():
    exp, suites = load_experiment(SPECS / "dribble.yaml")
    return compile_experiment(exp, suites).job("dribble_planner").spec


@pytest.fixture(scope="module")
def controller():
    return load_controller(pretrained_dir("go1_trot"))


def _env(spec, controller, n=2, **options):
    task = spec.stage.task
    return make_dribble_env(spec, controller, DribbleDomain.training(spec.sim, task), task, spec.stage.observation,
                            n, **options)


def test_observation_layout_is_the_task_blocks_in_order(planner_spec, controller):
    env = _env(planner_spec, controller, training=False)
    task, obs = planner_spec.stage.task, planner_spec.stage.observation
    assert env.obs_layout.blocks == tuple(spaces.planner_common_blocks(obs) + task.observation_blocks())
    assert [b for b, _ in task.observation_blocks()] == ["ball_pos_history", "robot_pos_history", "heading_sin_cos",
                                                         "ball_command", "ball_command_heading_frame"]
    assert env.observe().shape == (2, env.obs_layout.size) == (2, 31)
    assert env.get_observations()["privileged"].shape == (2, env.critic_layout.size) == (2, 8)
    env.close()


def test_histories_are_newest_first_and_egocentric(planner_spec, controller):
    """After each planner step the ball's history is its (observed = true, in evaluation) positions at this and
    the last 3 steps, the robot's its own at the 4 steps before, all relative to the robot now in its heading
    frame; the heading and the command blocks follow."""
    env = _env(planner_spec, controller, training=False)
    sl = env.obs_layout.slices()
    robots, balls = [env.robot_xy()], [env.ball_xy()]
    rng = np.random.default_rng(0)
    for _ in range(6):
        a = rng.uniform(-0.3, 0.3, size=(2, 17))
        a[:, 14] = 0.5  # walk forward
        _, _, _, info = env.advance(a)
        assert not info["fell"].any()
        robots.append(info["robot_xy"])
        balls.append(info["ball_xy"])
        obs = env.observe()
        k = len(robots) - 1
        yaw = quat_to_rpy(env.ctrl.sim.qpos[:, 3:7])[:, 2]
        for i in range(4):
            b = balls[max(k - i, 0)]
            np.testing.assert_allclose(obs[:, sl["ball_pos_history"]][:, 2 * i:2 * i + 2],
                                       rotate_yaw(b - robots[k], yaw), atol=1e-5)
            r = robots[max(k - 1 - i, 0)]
            np.testing.assert_allclose(obs[:, sl["robot_pos_history"]][:, 2 * i:2 * i + 2],
                                       rotate_yaw(r - robots[k], yaw), atol=1e-5)
        s, th = env.command[:, 0], env.command[:, 1]
        np.testing.assert_allclose(obs[:, sl["heading_sin_cos"]], np.stack([np.sin(yaw), np.cos(yaw)], 1), atol=1e-6)
        np.testing.assert_allclose(obs[:, sl["ball_command"]], np.stack([s, np.sin(th), np.cos(th)], 1), atol=1e-6)
        np.testing.assert_allclose(obs[:, sl["ball_command_heading_frame"]],
                                   np.stack([s * np.cos(th - yaw), s * np.sin(th - yaw)], 1), atol=1e-5)
    env.close()


def test_env_pays_robot_ball_yaw_from_the_step_it_ends(planner_spec, controller):
    """The env's robot_ball_yaw part is the term on the step's end state (base to ball, heading, the command the
    step was taken under), times its weight."""
    from hilma.spec.reward import term

    task = planner_spec.stage.task
    task = task.model_copy(update={"rewards": {**task.rewards, "robot_ball_yaw": term(0.7, sigma=2.0)}})
    env = make_dribble_env(planner_spec, controller, DribbleDomain.training(planner_spec.sim, task), task,
                           planner_spec.stage.observation, 2, training=False)
    a = np.zeros((2, 17))
    a[:, 14] = 0.5
    for _ in range(3):
        _, _, _, info = env.advance(a)
    th = info["command"][:, 1]
    u = (info["ball_xy"] - info["robot_xy"]) / info["robot_ball_dist"][:, None]
    h = np.stack([np.cos(info["robot_yaw"]), np.sin(info["robot_yaw"])], 1)
    want = 0.7 * np.exp(-2.0 * ((1 - u[:, 0] * np.cos(th) - u[:, 1] * np.sin(th)) + (1 - (u * h).sum(1))))
    np.testing.assert_allclose(info["reward_terms"]["robot_ball_yaw"], want, rtol=1e-9)
    assert 0 < want.min() and want.max() <= 0.7
    env.close()


def test_env_pays_robot_walk_angle_on_the_robots_displacement_over_the_step(planner_spec, controller):
    """The env's robot_walk_angle part is the term on the robot's displacement over the planner step divided by the
    step's time, times its weight; residual_lateral_offset's is the term on the step's Bezier points."""
    from hilma.spec.reward import term

    task = planner_spec.stage.task
    task = task.model_copy(update={"rewards": {**task.rewards, "robot_walk_angle": term(0.6, sigma_rad=0.5,
                                                                                         min_speed_m_s=0.05),
                                               "residual_lateral_offset": term(0.4, sigma_m=0.03)}})
    env = make_dribble_env(planner_spec, controller, DribbleDomain.training(planner_spec.sim, task), task,
                           planner_spec.stage.observation, 2, training=False)
    a = np.zeros((2, 17))
    a[:, 14] = 0.5
    a[0, 3] = -0.8  # pair 0's p1_y to the right in env 0
    for _ in range(3):
        before = env.robot_xy()
        _, _, _, info = env.advance(a)
    vel = (info["robot_xy"] - before) / info["step_s"][:, None]
    state = dt.DribbleState(ball_vel_xy=info["ball_vel"], command_speed=info["command"][:, 0],
                            command_angle=info["command"][:, 1], robot_ball_dist=info["robot_ball_dist"],
                            robot_vel_xy=vel)
    want = 0.6 * dt.robot_walk_angle(state, sigma_rad=0.5, min_speed_m_s=0.05)
    np.testing.assert_allclose(info["reward_terms"]["robot_walk_angle"], want, rtol=1e-9)
    np.testing.assert_allclose(info["robot_vel"], vel, rtol=1e-12)
    lateral = env.action_to_goal(a)[0][:, :, [1, 3, 6]].mean(axis=(1, 2))  # the step's Bezier points
    np.testing.assert_allclose(info["reward_terms"]["residual_lateral_offset"], 0.4 * np.exp(-(lateral / 0.03) ** 2))
    assert lateral[0] < lateral[1]
    assert np.abs(vel).sum(1).min() > 0.05  # walking: the direction counted
    env.close()


def test_env_applies_the_drag_of_each_episode(planner_spec, controller):
    ep = [DribbleEpisode(0.0, (0.5, 0.0), 0.2, 0.3), DribbleEpisode(1.0, (0.5, 0.1), 0.25, 0.7)]
    env = _env(planner_spec, controller, training=False, episodes=ep)
    np.testing.assert_allclose(env.drag.coefficient, [0.3, 0.7])
    np.testing.assert_allclose([m.body_mass[env.ball_body] for m in env.ctrl.sim.models], [0.2, 0.25])
    env.ctrl.sim.add_qvel_columns(None, env.ball_dof, np.array([[0.5, -1.0], [0.0, 2.0]]))
    xfrc = env.ctrl.sim.substep_forces()
    v = env.ctrl.sim.qvel[:, env.ball_dof:env.ball_dof + 2]
    np.testing.assert_allclose(xfrc[:, env.ball_body, :2], planar_drag_force(v, np.array([0.3, 0.7])))
    assert not np.delete(xfrc, env.ball_body, axis=1).any() and not xfrc[:, env.ball_body, 2:].any()
    env.close()


def test_training_perturbations_kick_and_replace_the_ball(planner_spec, controller):
    task = planner_spec.stage.task.model_copy(update={"kick_prob": 1.0, "replace_prob": 0.0,
                                                       "observation_refresh_prob": 0.0})
    env = make_dribble_env(planner_spec, controller, DribbleDomain.training(planner_spec.sim, task), task,
                           planner_spec.stage.observation, 4, training=True)
    seen = env.ball_obs.copy()
    env._perturb()
    v = env.ctrl.sim.qvel[:, env.ball_dof:env.ball_dof + 2]
    assert (np.abs(v) > 0).all() and (np.abs(v) <= task.kick_max_m_s).all()
    env._after_ctrl_step(np.ones(4, dtype=bool))  # never refreshed: the observed ball stays where it was seen
    np.testing.assert_array_equal(env.ball_obs, seen)
    env.task = task.model_copy(update={"kick_prob": 0.0, "replace_prob": 1.0})
    env._perturb()
    d = np.linalg.norm(env.ball_xy() - env.robot_xy(), axis=1)
    assert (d >= task.ball_clearance_m).all() and (np.abs(env.ball_xy() - env.robot_xy()) <= 1.0).all()
    assert not env.ctrl.sim.qvel[:, env.ball_dof:env.ball_dof + 6].any()  # placed at rest
    env.close()


@pytest.mark.parametrize("protocol", [True, False])
def test_an_episode_does_not_depend_on_the_episodes_beside_it(planner_spec, controller, protocol):
    """The evaluation protocol's envs (fixed episodes) draw their commands, the ball detector's noise and the
    controller env's numbers from streams of their own: env 1 restarting twice (as after a fall) or being held
    leaves envs 0 and 2 stepping exactly the same, in the gazebo-like domain's noisy detector. Without the fixed
    episodes (training: one stream for the batch) the restarts shift the others' noise (the check can fail)."""
    from hilma.eval.dribble import protocol_episodes
    from hilma.spec.catalog import load_suite

    task = planner_spec.stage.task
    suite = load_suite("dribble-tracking-gazebo-like")
    domain = DribbleDomain.of_suite(suite, planner_spec, task)
    assert domain.position_noise_m > 0
    episodes = protocol_episodes(suite, task)[:3] if protocol else None
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, size=(3, 17))

    def step(env):
        env.advance(actions)
        obs = env.observe()
        return np.concatenate([obs[[0, 2]].ravel(), env.ctrl.sim.state[[0, 2]].ravel(), env.command[[0, 2]].ravel()])

    def make():
        return make_dribble_env(planner_spec, controller, domain, task, planner_spec.stage.observation, 3,
                                training=False, episodes=episodes)

    assert others_unshifted_by_restarts(make, step, steps=5, restart_at=(1, 3)) == protocol


def test_env_state_round_trip_is_exact(planner_spec, controller, tmp_path):
    from test_exact_resume import same

    g = np.random.default_rng(1)
    actions = [g.uniform(-1, 1, size=(3, 17)) for _ in range(16)]
    short = planner_spec.stage.task.model_copy(update={"episode_length_s": 1.0, "kick_prob": 0.05,
                                                        "replace_prob": 0.05, "drag_resample_s": 0.5,
                                                        "command_resample_s": 0.5})
    spec = planner_spec.model_copy(update={"stage": planner_spec.stage.model_copy(update={"task": short})})
    a = _env(spec, controller, 3, randomization=spec.stage.randomization)
    for x in actions[:8]:
        a.advance(x)
    torch.save(a.state_dict(), tmp_path / "env.pt")
    b = _env(spec, controller, 3, randomization=spec.stage.randomization, seed=7)
    b.load_state_dict(torch.load(tmp_path / "env.pt", weights_only=True))
    ends = 0
    for x in actions[8:]:
        ra, ta, ua, ia = a.advance(x)
        rb, tb, ub, ib = b.advance(x)
        assert same([ra, ta, ua, ia["ball_vel"], a.observe(), a.critic_observation()],
                    [rb, tb, ub, ib["ball_vel"], b.observe(), b.critic_observation()]) == []
        ends += int((ta | ua).sum())
    assert ends > 0  # the steps after the restore went through episode ends too
    assert same(a.state_dict(), b.state_dict()) == []
    a.close(), b.close()


# ---------------------------------------------------------------- reward terms


def _state(**over) -> dt.DribbleState:
    fields = dict(ball_vel_xy=np.array([[0.5, 0.0], [0.0, 0.5], [-0.5, 0.0]]), command_speed=np.full(3, 0.5),
                  command_angle=np.zeros(3), robot_ball_dist=np.array([0.0, 0.5, 1.0]))
    return dt.DribbleState(**{**fields, **over})


def test_reward_terms_on_hand_built_states():
    s = _state()
    np.testing.assert_allclose(dt.ball_speed(s, sigma_m2_s2=0.5), [1.0, 1.0, 1.0])
    np.testing.assert_allclose(dt.ball_angle(s), [1.0, 0.75, 0.0])  # along, 90 deg off, against
    np.testing.assert_allclose(dt.close_ball(s, sigma_per_m=2.0), np.exp([0.0, -1.0, -2.0]))
    slow = _state(ball_vel_xy=np.array([[0.0, 0.0], [0.3, 0.4], [1.0, 0.0]]))
    np.testing.assert_allclose(dt.ball_speed(slow, sigma_m2_s2=0.5), np.exp([-0.5, 0.0, -0.5]))
    # the velocity vector's error: 0 along the command, |(0.5, 0) - (0, 0.5)|^2 = 0.5 at 90 deg, 1.0 against
    np.testing.assert_allclose(dt.ball_velocity(s, sigma_m2_s2=0.25), np.exp([0.0, -2.0, -4.0]))
    np.testing.assert_allclose(dt.ball_velocity(slow, sigma_m2_s2=0.25), np.exp([-1.0, -0.8, -1.0]))
    assert set(dt.REWARD_TERMS) == set(DribbleTask().rewards) | {"ball_velocity", "robot_ball_yaw", "ball_angle_gauss",
                                                                 "robot_walk_angle", "residual_lateral_offset"}


def test_ball_angle_gauss_charges_a_direction_miss_at_any_commanded_speed():
    """Along the command, 20 deg and 40 deg off at 0.35 m/s, 20 deg off at 1 m/s (the same as at 0.35), the ball
    still under a moving command, and a command too slow to give a direction."""
    deg = np.deg2rad([0.0, 20.0, 40.0, 20.0, 0.0, 90.0])
    speed = np.array([0.35, 0.35, 0.35, 1.0, 0.35, 0.1])
    vel = speed[:, None] * np.stack([np.cos(deg), np.sin(deg)], axis=1)
    vel[4] = 0.0
    s = _state(ball_vel_xy=vel, command_speed=speed, command_angle=np.zeros(6), robot_ball_dist=np.zeros(6))
    sigma = np.deg2rad(20.0)
    np.testing.assert_allclose(dt.ball_angle_gauss(s, sigma_rad=sigma, min_speed_m_s=0.15),
                               [1.0, np.exp(-1.0), np.exp(-4.0), np.exp(-1.0), 0.0, 1.0], atol=1e-12)


def test_robot_walk_angle_charges_the_robots_own_direction_not_the_balls():
    """The robot walking along the command, 20 deg and 40 deg off it, standing still under a moving command, and
    under a command too slow to give a direction; the ball's velocity (here against the command) does not count."""
    deg = np.deg2rad([0.0, 20.0, -40.0, 0.0, 90.0])
    speed = np.array([0.35, 0.35, 0.35, 0.35, 0.1])
    vel = speed[:, None] * np.stack([np.cos(deg), np.sin(deg)], axis=1)
    vel[3] = 0.0
    s = _state(ball_vel_xy=np.tile([-0.5, 0.0], (5, 1)), command_speed=speed, command_angle=np.zeros(5),
               robot_ball_dist=np.zeros(5), robot_vel_xy=vel)
    sigma = np.deg2rad(20.0)
    np.testing.assert_allclose(dt.robot_walk_angle(s, sigma_rad=sigma, min_speed_m_s=0.15),
                               [1.0, np.exp(-1.0), np.exp(-4.0), 0.0, 1.0], atol=1e-12)


def test_residual_lateral_offset_pays_curves_centred_beside_the_trot():
    """The mean of both pairs' lateral points (p0_y, p1_y, p2_y), not each point: zero everywhere, one point of one
    pair off (its share of the six), everything 3 cm right, and right and left cancelling out."""
    res = np.zeros((4, 2, 7))
    res[1, 0, 3] = 0.06  # p1_y of pair 0: the mean is 0.01
    res[2, :, [1, 3, 6]] = -0.03
    res[3, 0, [1, 3, 6]], res[3, 1, [1, 3, 6]] = -0.05, 0.05
    res[:, :, [0, 2, 4, 5]] = 0.02  # the other points do not count
    s = _state(ball_vel_xy=np.zeros((4, 2)), command_speed=np.zeros(4), command_angle=np.zeros(4),
               robot_ball_dist=np.zeros(4), residual=res)
    np.testing.assert_allclose(dt.residual_lateral_offset(s, sigma_m=0.03), np.exp([0.0, -1 / 9, -1.0, 0.0]),
                               atol=1e-12)


def test_robot_ball_yaw_pays_a_robot_behind_the_ball_facing_it():
    """DribbleBot's robot_ball_yaw on hand-placed robots, the ball at the origin and the command along +x: behind
    it and facing it; behind it walking sideways (the shipped v1/v2 planners' way); in front of it facing it;
    beside it facing it (the same as sideways: one of the two alignments lost); and a command along +y."""
    robot = np.array([[-0.3, 0.0], [-0.3, 0.0], [0.3, 0.0], [0.0, -0.3], [0.0, -0.3]])
    yaw = np.array([0.0, -np.pi / 2, np.pi, np.pi / 2, np.pi / 2])
    s = _state(robot_ball_dist=np.full(5, 0.3), ball_vel_xy=np.zeros((5, 2)), command_speed=np.full(5, 0.5),
               command_angle=np.array([0.0, 0.0, 0.0, 0.0, np.pi / 2]), robot_to_ball_xy=-robot, robot_yaw=yaw)
    np.testing.assert_allclose(dt.robot_ball_yaw(s, sigma=2.0), np.exp([0.0, -2.0, -4.0, -2.0, 0.0]), atol=1e-12)


def test_reward_term_typo_is_a_spec_error(write):
    spec = write("d.yaml", "extends: " + str(SPECS / "dribble.yaml") + "\nname: d\nstages:\n"
                 "  - name: dribble_planner\n    task: {kind: dribble, rewards: {close_ball: {params: {sigma: 2}}}}\n")
    out = hilma("validate", spec)
    assert out.returncode == 2 and "close_ball: unknown parameter(s) sigma" in out.stderr
    assert "Traceback" not in out.stderr


# ---------------------------------------------------------------- measures on synthetic episodes


def _uturn_episode(suite: DribbleUTurnSuite, ramps=(1.0, 2.0), final=(0.0, 90.0, 180.0), dt_s=0.25, speed=0.35):
    """A ball that turns linearly over `ramps[j]` seconds after each turn command, to `final[j]`."""
    t_mid = np.arange(dt_s / 2, suite.end_s, dt_s)
    starts = [t for t, _ in suite.segments]
    ang = np.zeros_like(t_mid)
    for k, t in enumerate(t_mid):
        j = max(i for i, s in enumerate(starts) if s <= t)
        if j == 0:
            ang[k] = final[0]
        else:
            frac = min(1.0, (t - starts[j]) / ramps[j - 1])
            ang[k] = final[j - 1] + frac * (final[j] - final[j - 1])
    vel = speed * np.stack([np.cos(np.radians(ang)), np.sin(np.radians(ang))], axis=1)
    ball = np.cumsum(vel * dt_s, axis=0)
    robot = ball - 0.35 * vel / speed  # behind the ball
    return t_mid, vel, robot, ball


def test_uturn_measures_on_a_synthetic_turn():
    suite = DribbleUTurnSuite(name="u")
    t_mid, vel, robot, ball = _uturn_episode(suite, ramps=(0.5, 1.0))
    # The bar is on the ball's path along the 90-degree axis (y); a robot 0.35 m behind its ball makes both
    # paths together wider than the bar even for a turn this sharp, and that is reported beside it.
    m = uturn_measures(suite, t_mid, vel, robot, ball, max_dist=0.4, fell=False)
    assert m["width_m"] == pytest.approx(np.ptp(ball[:, 1]), abs=1e-3)
    assert m["paths_width_m"] == pytest.approx(np.ptp(np.concatenate([robot, ball])[:, 1]), abs=1e-3)
    assert m["paths_width_m"] > suite.max_width_m > m["width_m"] and m["width_ok"]
    t_mid, vel, robot, ball = _uturn_episode(suite)
    m = uturn_measures(suite, t_mid, vel, robot, ball, max_dist=0.4, fell=False)
    assert m["width_m"] <= suite.max_width_m and m["width_ok"]
    wide = uturn_measures(suite, t_mid, vel, robot, ball + [0.0, 0.0] + np.outer(t_mid > 20, [0.0, 0.5]),
                          max_dist=0.4, fell=False)  # the ball drifts 0.5 m further along the 90-degree axis
    assert not wide["width_ok"] and not wide["passed"]
    assert m["segment_direction_err_deg"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    # within 20 deg once 7/9 of a 90-degree ramp has passed: the first such sample, at 0.25 s spacing
    first = lambda ramp, turn: min(t for t in t_mid if t >= turn and 90 * (1 - (t - turn) / ramp) <= 20) - turn  # noqa
    assert m["turn_latency_s"] == pytest.approx([first(1.0, 9.6), first(2.0, 18.1)])
    assert m["direction_ok"] and m["latency_ok"] and m["ball_kept"] and m["passed"]
    # the robot's heading: facing the ball's direction, then walking sideways (90 deg clockwise) all the way
    facing = np.arctan2(vel[:, 1], vel[:, 0])
    ahead = uturn_measures(suite, t_mid, vel, robot, ball, 0.4, False, yaw=facing)
    assert ahead["heading_samples"] > 0 and ahead["heading_err_deg_sum"] == pytest.approx(0.0, abs=1e-9)
    side = uturn_measures(suite, t_mid, vel, robot, ball, 0.4, False, yaw=facing - np.pi / 2)
    assert side["heading_err_deg_sum"] / side["heading_samples"] == pytest.approx(90.0)
    assert side["passed"]  # the ball's measures do not see it
    assert "heading_samples" not in m
    rows = [{**side, "fell": False}, {**ahead, "fell": False, "heading_samples": 3 * side["heading_samples"]}]
    assert summarize_uturn(suite, rows)["robot_heading_error_deg"] == pytest.approx(22.5)  # pooled: 90 x 1/4


def test_uturn_measures_fail_what_they_should():
    suite = DribbleUTurnSuite(name="u")
    t_mid, vel, _, path = _uturn_episode(suite, final=(0.0, 90.0, 130.0))  # the second turn stops 50 deg short
    m = uturn_measures(suite, t_mid, vel, path, path, max_dist=1.2, fell=False)
    assert m["turn_latency_s"][1] is None and not m["latency_ok"]
    assert m["segment_direction_err_deg"][2] == pytest.approx(50.0) and not m["direction_ok"]
    assert not m["ball_kept"] and not m["passed"]
    wide = np.concatenate([path, [[0.0, path[:, 1].min() + 4.0]]])
    assert not uturn_measures(suite, t_mid, vel, wide, path, 0.4, False)["width_ok"]
    # a ball at rest has no direction: wrong directions while it stops do not count
    stopped = vel.copy()
    half0 = (t_mid > 5.0) & (t_mid < 9.6)
    stopped[half0] = [0.05, 0.05]  # |vx| + |vy| = 0.1 < 0.15, pointing 45 deg off
    assert uturn_measures(suite, t_mid, stopped, path, path, 0.4, False)["segment_direction_err_deg"][0] == 0.0
    assert not uturn_measures(suite, t_mid, vel, path, path, 0.4, fell=True)["passed"]


def test_tracking_measures_and_summary():
    suite = DribbleTrackingSuite(name="t", settle_s=3.0)
    k = 40
    age = np.arange(k) * 0.25
    command = np.tile([0.5, 0.0], (k, 1))
    vel = np.where((age >= 3.0)[:, None], [0.4, 0.3], [5.0, -5.0])  # the unsettled samples are far off
    m = tracking_measures(suite, command, age, vel, max_dist=0.6, fell=False)
    assert m["vel_samples"] == int((age >= 3.0).sum()) == m["direction_samples"]
    assert m["vel_sq_sum"] / m["vel_samples"] == pytest.approx(0.1)
    assert m["direction_err_deg_sum"] / m["direction_samples"] == pytest.approx(math.degrees(math.atan2(0.3, 0.4)))
    turned = tracking_measures(suite, command, age, vel, 0.6, False, yaw=np.full(k, -np.pi / 4))  # 45 deg clockwise
    assert turned["heading_err_deg_sum"] / turned["direction_samples"] == pytest.approx(45.0)
    lost = tracking_measures(suite, command * [0.0, 1.0], age, vel, max_dist=1.5, fell=True)
    assert lost["ball_lost"] and lost["direction_samples"] == 0  # a zero command has no direction
    rows = [{**m, "fell": False, "max_ball_dist_m": 0.6, "robot_ball_dist_mean_m": 0.4},
            {**lost, "fell": True, "max_ball_dist_m": 1.5, "robot_ball_dist_mean_m": 0.8}]
    out = summarize_tracking(suite, rows)
    assert out["ball_vel_rmse_m_s"] == pytest.approx(math.sqrt((m["vel_sq_sum"] + lost["vel_sq_sum"]) / (2 * 28)))
    assert out["ball_lost_rate_successes"] == 1 and out["falls"] == 1 and out["attempts"] == 2
    assert 0 < out["ball_lost_rate_ci_low"] < 0.5 < out["ball_lost_rate_ci_high"] < 1
    assert out["robot_heading_error_deg"] is None  # rows without the robot's heading
    with_heading = summarize_tracking(suite, [{**rows[0], **turned}, {**rows[1], "heading_err_deg_sum": 0.0}])
    assert with_heading["robot_heading_error_deg"] == pytest.approx(45.0)  # pooled over the direction samples


def test_walk_offset_is_the_robots_direction_from_its_heading_signed_and_pooled():
    """Facing +x and walking 30 deg to its right, then straight; samples standing still, under a standing command or
    not steady (an unsettled command) do not count; pooled over the episodes' samples (None without one)."""
    from hilma.spec.catalog import load_suite

    suite = load_suite("dribble-tracking")
    right = 0.4 * np.array([np.cos(np.radians(-30.0)), np.sin(np.radians(-30.0))])
    robot_vel = np.array([right, right, [0.4, 0.0], [0.0, 0.0], right, right])
    command = np.array([[0.5, 1.0], [0.5, 2.0], [0.5, 0.0], [0.5, 0.0], [0.0, 0.0], [0.5, 0.0]])  # [4]: no command
    steady = np.array([True] * 5 + [False])
    m = walk_offset(suite, robot_vel, command, np.zeros(6), steady)
    assert m["walk_samples"] == 3 and m["walk_offset_deg_sum"] == pytest.approx(-60.0)
    turned = walk_offset(suite, robot_vel[:1], command[:1], np.full(1, np.radians(-30.0)), steady[:1])
    assert turned["walk_offset_deg_sum"] == pytest.approx(0.0, abs=1e-9)  # it faces where it walks
    assert pooled_walk_offset([m, turned]) == pytest.approx(-15.0)
    assert pooled_walk_offset([{"walk_samples": 0, "walk_offset_deg_sum": 0.0}]) is None


def test_a_uturns_steady_samples_are_its_segments_second_halves():
    from hilma.eval.dribble import segment_second_halves
    from hilma.spec.catalog import load_suite

    suite = load_suite("dribble-uturn")  # segments from 0, 9.6 and 18.1 s to 31.5 s
    t = np.array([1.0, 4.7, 5.0, 9.5, 9.7, 14.0, 17.0, 24.0, 31.0, 31.6])
    np.testing.assert_array_equal(segment_second_halves(suite, t),
                                  [False, False, True, True, False, True, True, False, True, False])


# ---------------------------------------------------------------- registry and spec


def test_registry_entry_and_suites():
    e = task_entry("dribble")
    assert e.learners == ("ppo",) and e.unsupported("ppo") is None and "built: ppo" in e.unsupported("droq")
    assert e.env_class().__name__ == "DribbleEnv" and e.terms().REWARD_TERMS is dt.REWARD_TERMS
    assert planner_task_for_suite("dribble_uturn") is e and planner_task_for_suite("dribble_tracking") is e
    assert e.job("run_planner_job").__module__ == "hilma.run.jobs.dribble"


def test_spec_compiles_with_a_ppo_planner_and_its_critic():
    exp, suites = load_experiment(SPECS / "dribble.yaml")
    graph = compile_experiment(exp, suites)
    assert [j.kind for j in graph.jobs] == ["train_controller"] + ["train_planner"] * 6 + ["evaluate"]
    # each fine-tuning stage starts from the one before; the evaluation takes the last
    chain = ["dribble_planner", "dribble_direction", "dribble_angle", "dribble_walk", "dribble_lateral",
             "dribble_symmetric"]
    assert [graph.job(n).needs for n in chain[1:]] == [("controller", source) for source in chain[:-1]]
    assert graph.job("evaluate").needs == ("dribble_symmetric",)
    assert graph.job("dribble_symmetric").learner.hyperparameters["symmetry"] == {"data_augmentation": True,
                                                                                  "mirror_loss_coef": 1.0}
    planner = graph.job("dribble_planner")
    assert planner.env.observation["actor"]["size"] == 31 and planner.env.observation["privileged"]["size"] == 8
    assert planner.learner.networks["critic"]["layers"][0] == 39 and planner.learner.algorithm == "ppo"
    assert set(planner.spec.suites) == set() and set(graph.job("evaluate").spec.suites) == {
        "dribble-tracking", "dribble-uturn", "dribble-tracking-gazebo-like", "dribble-uturn-gazebo-like"}
    assert graph.job("controller").hash == "0f093d17fde1"  # pretrained:go1_trot's, cached
    smoke = compile_experiment(exp, suites, smoke=True).job("dribble_planner").spec.stage
    assert (smoke.budget.iterations, smoke.budget.num_envs, smoke.algorithm.num_steps_per_env) == (2, 4, 8)
    uturn = compile_experiment(exp, suites, smoke=True).job("evaluate").spec.suites["dribble-uturn"]
    assert uturn.segments == ((0.0, 0.0), (1.0, 90.0), (2.0, 180.0)) and uturn.end_s == 3.0


def test_bench_planner_takes_the_task():
    from hilma.eval.bench import bench_planner

    out = bench_planner(seconds=0.9, num_envs=2, task="dribble")
    for key in ("dribble_env_steps_per_s", "navload_env_steps_per_s", "ppo_samples_per_s"):
        assert out[key] > 0 and math.isfinite(out[key]), key
    assert out["task"] == "dribble" and out["ppo_iterations"] >= 1 and 0 < out["ppo_collection_fraction"] < 1
    bad = hilma("bench", "planner", "--task", "dribbel", timeout=60)
    assert bad.returncode == 2 and "--task" in bad.stderr and "Traceback" not in bad.stderr
