"""NavLoad: planner action mapping and clipping, reward terms, the gazebo-like domain really differs, protocol."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from hilma.envs import navload_terms as terms
from hilma.envs.navload import NavLoadDomain, NavLoadEnv
from hilma.eval.navload import protocol_episodes, results_table
from hilma.spec.catalog import load_suite
from hilma.compile import compile_experiment
from hilma.spec.experiment import ControllerStage, Experiment
from hilma.spec.job import JobSpec
from hilma.spec.gait import GaitSpec
from hilma.spec.observation import ObservationSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.tasks.navload import NavLoadTask


def controller_job_spec() -> JobSpec:
    """A controller job's spec with the code's defaults (what a planner env reads of its controller)."""
    exp = Experiment(name="c", stages=(ControllerStage(name="c", eval_suite=None),))
    return compile_experiment(exp, {}).job("c").spec


def make_env(domain: NavLoadDomain | None = None, num_envs=2, task: NavLoadTask | None = None, **kw) -> NavLoadEnv:
    task = task or NavLoadTask()
    return NavLoadEnv(robot=RobotSpec(), gait=GaitSpec(), residual=ResidualSpec(), task=task,
                      observation=ObservationSpec(history_steps=0, privileged_critic=False),
                      controller=controller_job_spec(),
                      controller_policy=lambda o: torch.zeros(o.shape[0], 12),
                      domain=domain or NavLoadDomain.training(SimSpec(), task), num_envs=num_envs, **kw)


def test_action_mapping_spans_and_clips_to_the_residual_ranges():
    env = make_env()
    r = ResidualSpec()
    lo, hi = np.asarray(r.lows()), np.asarray(r.highs())
    pairs, cmd = env.action_to_goal(np.stack([-np.ones(17), np.ones(17)]))
    np.testing.assert_allclose(pairs[0], np.stack([lo, lo]))
    np.testing.assert_allclose(pairs[1], np.stack([hi, hi]))
    np.testing.assert_allclose(cmd, [[-1, -0.3, -1], [1, 0.3, 1]])
    pairs, cmd = env.action_to_goal(np.stack([np.full(17, -7.0), np.zeros(17)]))  # out of range: clipped
    np.testing.assert_allclose(pairs[0], np.stack([lo, lo]))
    np.testing.assert_allclose(pairs[1], np.stack([(lo + hi) / 2] * 2))
    np.testing.assert_allclose(cmd[1], [0, 0, 0], atol=1e-12)
    env.step(np.stack([np.ones(17), np.ones(17)]))
    np.testing.assert_allclose(env.ctrl.bezier_pairs[0], np.stack([hi, hi]))  # the controller got it


def test_goal_map_action_of_inverts_the_mapping_and_refuses_goals_outside_the_ranges():
    from hilma.envs.planner_step import GoalMap

    goal_map = GoalMap(ResidualSpec(), GaitSpec())
    action = np.random.default_rng(3).uniform(-1, 1, (5, 17))
    np.testing.assert_allclose(goal_map.action_of(*goal_map(action)), action, atol=1e-12)
    zero = goal_map.action_of(np.zeros((1, 2, 7)), [[0.4, 0.0, 0.0]])
    pairs, cmd = goal_map(zero)
    np.testing.assert_allclose(pairs, 0.0, atol=1e-12)
    np.testing.assert_allclose(cmd, [[0.4, 0.0, 0.0]])
    with pytest.raises(ValueError, match="outside"):
        goal_map.action_of(np.zeros((1, 2, 7)), [[5.0, 0.0, 0.0]])


def test_planner_step_lasts_one_swing_and_observes_the_layout():
    env = make_env()
    obs = env.reset()
    assert obs.shape == (2, env.obs_layout.size) == (2, 20)
    np.testing.assert_allclose(obs[:, env.obs_layout.slices()["goal_pos"]], env.goal)
    paper = make_env(task=NavLoadTask(robot_frame_obs=False))  # the paper's layout: global frame only
    assert paper.reset().shape == (2, 16) and paper.obs_layout.slices()["goal_pos"] == slice(14, 16)
    t0 = env.ctrl.clock
    env.step(np.zeros((2, 17)))
    assert 0.2 <= env.ctrl.clock - t0 <= 0.3  # one swing phase, T_g / 2 = 0.25 s


def test_robot_frame_observation_rotates_the_global_positions():
    from hilma.envs.navload import Episode

    # robot at the origin facing +y (yaw 90 deg), load 1 m along +x, goal 1 m beyond the load along +y
    ep = Episode(robot_xy_yaw=(0.0, 0.0, np.pi / 2), load_xy=(1.0, 0.0), goal_xy=(1.0, 1.0))
    env = make_env(task=NavLoadTask(robot_frame_obs=True), num_envs=1, episodes=[ep])
    obs = env.reset()
    sl = env.obs_layout.slices()
    assert obs.shape == (1, 20) and env.obs_layout.size == 20
    np.testing.assert_allclose(obs[0, sl["load_minus_robot_heading_frame"]], [0.0, -1.0], atol=0.02)  # on the right
    np.testing.assert_allclose(obs[0, sl["goal_minus_load_heading_frame"]], [1.0, 0.0], atol=0.02)  # straight ahead
    np.testing.assert_allclose(obs[0, sl["goal_pos"]], [1.0, 1.0])  # the paper's global frame is still there


def test_load_history_observes_where_the_load_was_seen_from_where_it_is_seen_now():
    """NavLoadTask.load_history_steps: (where the load was seen at the last H returned observations) - (where it
    is seen now), in the robot's heading frame, newest first; zeros at an episode's start; in the env state."""
    from hilma.envs.frames import quat_to_rpy, rotate_yaw
    from hilma.envs.navload import Episode

    ep = Episode(robot_xy_yaw=(0.0, 0.0, np.pi / 2), load_xy=(1.0, 0.0), goal_xy=(1.0, 1.0))
    task = NavLoadTask(load_history_steps=2)
    env = make_env(task=task, num_envs=1, episodes=[ep])
    sl = env.obs_layout.slices()["load_motion_heading_frame"]
    assert env.obs_layout.blocks[-1] == ("load_motion_heading_frame", 4) and env.obs_dim == 24
    np.testing.assert_array_equal(env.reset()[0, sl], np.zeros(4))
    env.ctrl.sim.qvel[:, env.load_dof:env.load_dof + 2] = (0.0, 1.5)  # the load slides along +y (world)
    seen = [env.load_xy()[0]]
    for _ in range(2):
        obs = env.step(np.zeros((1, 17)))[0]
        seen.insert(0, env.load_xy()[0])
    yaw = quat_to_rpy(env.ctrl.sim.qpos[:, 3:7])[:, 2]
    want = np.concatenate([rotate_yaw((seen[i] - seen[0])[None], yaw)[0] for i in (1, 2)])
    np.testing.assert_allclose(obs[0, sl], want, atol=1e-6)
    # facing +y: the load slid ~0.11 m along +y in the first step (v^2 / 2 mu g at the floor's 1.0) and rested in
    # the second, so the older sighting is behind where it is seen now (x < 0) and the newer one where it is
    assert want[2] < -0.1 and abs(want[0]) < 0.01 and abs(want[1]) < 0.02 and abs(want[3]) < 0.02
    # the env state carries the history: a restored env observes the same
    twin = make_env(task=task, num_envs=1, episodes=[ep])
    twin.load_state_dict(env.state_dict())
    np.testing.assert_array_equal(twin.observe()[0, sl], env.observe()[0, sl])
    # a new episode starts with no motion
    near = Episode(robot_xy_yaw=(0.0, 0.0, 0.0), load_xy=(1.0, 0.0), goal_xy=(1.3, 0.0))
    env = make_env(task=task.model_copy(update={"end_on_success": True}), num_envs=1, episodes=[near, ep])
    env.ctrl.sim.qvel[:, env.load_dof:env.load_dof + 2] = (1.0, 0.0)
    obs, _, _, truncated, _ = env.step(np.zeros((1, 17)))
    assert truncated[0]
    np.testing.assert_array_equal(obs[0, sl], np.zeros(4))


def test_end_on_success_truncates_the_episode_when_the_load_reaches_the_goal():
    from hilma.envs.navload import Episode

    near = Episode(robot_xy_yaw=(0.0, 0.0, 0.0), load_xy=(1.0, 0.0), goal_xy=(1.3, 0.0))  # already in the disc
    far = Episode(robot_xy_yaw=(0.0, 0.0, 0.0), load_xy=(1.0, 0.0), goal_xy=(1.0, 3.0))
    next_start = Episode(robot_xy_yaw=(0.0, 0.0, 0.0), load_xy=(1.0, 0.0), goal_xy=(1.0, -3.0))
    for end in (False, True):
        env = make_env(task=NavLoadTask(end_on_success=end), num_envs=2, episodes=[near, far, next_start])
        goals = env.goal.copy()
        _, _, terminated, truncated, info = env.step(np.zeros((2, 17)))
        assert list(info["success"]) == [True, False] and not terminated.any()
        assert list(truncated) == [end, False]  # a truncation: the value past it is bootstrapped
        assert (env.goal[0] != goals[0]).any() == end and (env.goal[1] == goals[1]).all()  # env 0 restarted


def test_training_randomization_draws_latency_per_env_and_fixed_domains_have_none():
    from hilma.spec.randomization import RandomizationSpec
    rand = RandomizationSpec.model_validate({"dynamics": {"latency_s": [0.0, 0.02], "push_max_vel_m_s": 0.0}})
    env = make_env(num_envs=16, randomization=rand)
    steps = env.ctrl.sim.latency_steps
    assert steps.min() >= 0 and steps.max() <= 4 and len(set(steps.tolist())) > 1  # 0-20 ms at 5 ms steps
    assert len({m.actuator_gainprm[0, 0] for m in env.ctrl.sim.models}) > 1  # PD gains randomised too
    env.step(np.zeros((16, 17)))
    assert not make_env().ctrl.sim.latency_steps.any()


def test_explicit_pd_latency_is_per_env():
    """Gazebo-like PD at 1 kHz: an env whose latency is one whole step applies only the previous targets."""
    ctrl = make_env(NavLoadDomain.from_suite(load_suite("gazebo-like")), num_envs=2).ctrl
    sim = ctrl.sim
    nsub = int(sim.latency_steps[0])  # the suite's 20 ms = one 50-Hz step of 20 physics steps
    qpos, a = np.tile(sim.qpos[0], (2, 1)), np.tile(ctrl.default_q + ctrl.q_gravity_offset, (2, 1))
    b = a + 0.2
    sim.step(a, nsub)  # a first step gives the sim targets to hold; reset() then sets them per env
    sim.reset(None, qpos, ctrl=a)
    sim.set_latency([0], 0)
    sim.step(b, nsub)
    late, prompt = sim.qpos[1].copy(), sim.qpos[0].copy()
    sim.reset(None, qpos, ctrl=a)
    sim.set_latency(None, 0)
    sim.step(a, nsub)  # what env 1 should have done: hold a for the whole step
    np.testing.assert_array_equal(late, sim.qpos[1])
    assert np.abs(prompt - sim.qpos[0]).max() > 1e-4  # env 0 had no latency and moved toward b


def test_reward_terms():
    s = terms.NavLoadState(load_goal_dist=np.array([0.9, 1.2]), prev_load_goal_dist=np.array([1.0, 1.0]),
                           robot_load_dist=np.array([0.0, 2.0]))
    np.testing.assert_allclose(terms.move_load(s), [0.1, -0.2])
    np.testing.assert_allclose(terms.close_load(s, sigma_per_m=1.0), [1.0, np.exp(-2.0)])
    assert terms.success(np.array([0.59, 0.61]), 0.6).tolist() == [True, False]
    np.testing.assert_allclose(terms.rest_at_goal(s, sigma_m=0.2), [0.0, 0.0])  # no episode ends at rest
    ends = terms.NavLoadState(load_goal_dist=np.array([0.0, 0.2, 0.0]), prev_load_goal_dist=np.zeros(3),
                              robot_load_dist=np.zeros(3), ended_at_rest=np.array([True, True, False]))
    np.testing.assert_allclose(terms.rest_at_goal(ends, sigma_m=0.2), [1.0, np.exp(-1.0), 0.0])
    moved = terms.NavLoadState(load_goal_dist=np.zeros(2), prev_load_goal_dist=np.zeros(2),
                               robot_load_dist=np.array([0.5, 1.0]), prev_robot_load_dist=np.array([1.0, 1.0]))
    np.testing.assert_allclose(terms.approach_load(moved, sigma_per_m=1.0), [np.exp(-0.5) - np.exp(-1.0), 0.0])
    assert terms.approach_load(s, sigma_per_m=1.0).tolist() == [0.0, 0.0]  # no previous distance: nothing


def test_gazebo_like_domain_differs_from_training_in_the_compiled_models():
    suite = load_suite("gazebo-like")
    train = make_env(num_envs=1)
    gaz = make_env(NavLoadDomain.from_suite(suite), num_envs=1)
    mt, mg = train.ctrl.model, gaz.ctrl.model
    assert mt.opt.timestep == 0.005 and mg.opt.timestep == 0.001
    assert mt.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL and mg.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert mg.opt.impratio == suite.sim.impratio != mt.opt.impratio
    foot_t, foot_g = mt.geom("FL_foot_geom").id, mg.geom("FL_foot_geom").id
    assert mt.geom_condim[foot_t] == 3 and mg.geom_condim[foot_g] == 6
    assert mt.geom_friction[mt.geom("floor").id, 0] != mg.geom_friction[mg.geom("floor").id, 0]
    lt, lg = mt.body("load").id, mg.body("load").id
    assert mt.body_mass[lt] == pytest.approx(NavLoadTask().load_mass_kg)
    assert mg.body_mass[lg] == pytest.approx(suite.load_mass_kg) and mg.body_mass[lg] != mt.body_mass[lt]
    assert mg.geom_type[mg.geom("load_geom").id] == mujoco.mjtGeom.mjGEOM_MESH  # bevelled, not a box
    assert mt.geom_friction[mt.geom("load_geom").id, 0] != mg.geom_friction[mg.geom("load_geom").id, 0]
    # PD: MuJoCo position actuators at 200 Hz in training; torque motors + explicit PD at 1 kHz in the suite
    assert mt.actuator_biastype[0] == mujoco.mjtBias.mjBIAS_AFFINE
    assert mg.actuator_biastype[0] == mujoco.mjtBias.mjBIAS_NONE
    assert (gaz.ctrl.sim.latency_steps == round(suite.action_latency_s / 0.001)).all() and gaz.ctrl.sim.zero_torque_speed is not None
    assert gaz.ctrl.sim.available_torque(np.full(12, 15.0))[0] < 23.7 * 0.6  # torque falls with speed
    # load position noise, larger near the robot
    load = gaz.obs_layout.slices()["load_pos"]
    obs = np.stack([gaz.observe()[0, load] for _ in range(50)])
    assert obs.std(axis=0).max() > 0.01
    assert np.allclose(np.stack([train.observe()[0, load] for _ in range(5)]).std(axis=0), 0)


def _load_speed_after_drops(suite, seconds: float = 4.0) -> np.ndarray:
    """Drop the load with a random spin, robot 5 m away, through the suite's own sim; its speed at the end."""
    env = make_env(NavLoadDomain.from_suite(suite), num_envs=4)
    sim, m = env.ctrl.sim, env.ctrl.model
    rng = np.random.default_rng(0)
    qpos, qvel = sim.qpos.copy(), np.zeros((4, m.nv))
    qpos[:, 0] = -5.0
    a, v = env.load_qpos, int(m.jnt_dofadr[m.joint("load_root").id])
    quat = rng.normal(size=(4, 4))
    qpos[:, a:a + 3], qpos[:, a + 3:a + 7] = (0.0, 0.0, 0.25), quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qvel[:, v:v + 2], qvel[:, v + 3:v + 6] = rng.uniform(-1, 1, (4, 2)), rng.uniform(-8, 8, (4, 3))
    joints = qpos[:, 7:19].copy()
    sim.reset(None, qpos, qvel, joints)
    for _ in range(round(seconds / 0.02)):
        sim.step(joints, 20)
    return np.linalg.norm(sim.qvel[:, v:v + 3], axis=1)


def test_gazebo_like_load_comes_to_rest():
    """A dropped load must settle. With the solver's warmstart carried (plain MuJoCo stepping) it does at the
    suite's impratio; started cold at every physics step, the same physics keeps it moving."""
    suite = load_suite("gazebo-like")
    assert suite.sim.impratio == 10.0 and suite.sim.warmstart == "carried"
    assert _load_speed_after_drops(suite).max() < 0.02  # the protocol's "at rest"
    cold = suite.model_copy(update={"sim": suite.sim.model_copy(update={"warmstart": "cold"})})
    assert _load_speed_after_drops(cold).max() > 0.3  # the check can fail


def test_protocol_is_table_one():
    suite = load_suite("gazebo-like")
    eps = protocol_episodes(suite)
    assert len(eps) == 8 and {a for _, _, a in eps} == {0, 1}
    goals = {tuple(np.subtract(e.goal_xy, e.load_xy)) for e, _, _ in eps}
    assert goals == {(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)}
    assert all(e.load_xy == (1.0, 0.0) and e.robot_xy_yaw[:2] == (0.0, 0.0) for e, _, _ in eps)
    md, csv = results_table([{"policy": "a", "domain": "train", "success_rate": 1.0, "avg_time_s": 20.0},
                             {"policy": "a", "domain": "gazebo-like", "success_rate": 0.875, "avg_time_s": None}])
    assert "| a | 100.0% | 20.0 | 87.5% | - |" in md and csv.splitlines()[1] == "a,1.0000,20.00,0.8750,"


def test_training_sim_draws_the_load_floor_friction_per_episode_and_a_low_one_slides_further():
    """NavLoadTask.load_floor_friction: each training episode's load-floor pair takes a friction from the range, in
    its env's own model and in the env state; a load launched at 0.6 m/s slides further at the range's low end."""
    task = NavLoadTask(load_floor_friction={"low": 0.3, "high": 0.9})
    env = make_env(task=task, num_envs=8)
    pair = env._load_floor_pair
    mus = np.array([m.pair_friction[pair, 0] for m in env.ctrl.sim.models])
    assert pair >= 0 and ((mus >= 0.3) & (mus <= 0.9)).all() and mus.std() > 0.05
    np.testing.assert_array_equal(mus, env.load_floor_mu)
    twin = make_env(task=task, num_envs=8, seed=5)
    twin.load_state_dict(env.state_dict())
    np.testing.assert_array_equal([m.pair_friction[pair, 0] for m in twin.ctrl.sim.models], mus)
    env.ctrl.reset_envs(np.array([0]))
    assert env.load_floor_mu[0] != mus[0]  # a new episode, a new draw
    assert make_env().ctrl.model.npair == 0  # without the field: the scene as before, no pair
    # with the training spec's dynamics randomization (latency, per-env PD; friction [1, 1]) the draw is the same
    from hilma.spec.randomization import RandomizationSpec
    rand = RandomizationSpec.model_validate({"dynamics": {"enabled": True, "kp_scale": [0.9, 1.1], "friction": [1, 1],
                                                          "latency_s": [0.0, 0.02], "push_max_vel_m_s": 0.0}})
    randomized = make_env(task=task, num_envs=8, randomization=rand)
    np.testing.assert_array_equal([m.pair_friction[pair, 0] for m in randomized.ctrl.sim.models], mus)
    # an evaluation's training sim is every planner's: no draw, no pair
    protocol = make_env(NavLoadDomain.training(SimSpec(), task, protocol=True), task=task)
    assert protocol.ctrl.model.npair == 0 and np.isnan(protocol.load_floor_mu).all()
    with pytest.raises(ValueError, match="must be > 0"):
        NavLoadTask(load_floor_friction={"low": 0.0, "high": 0.9})
    from hilma.spec.experiment import PlannerStage
    with pytest.raises(ValueError, match="randomization.dynamics.friction does not scale"):
        PlannerStage(name="p", controller="c", task=task, algorithm={"kind": "droq"},
                     randomization={"dynamics": {"enabled": True, "friction": [0.5, 1.25]}})

    def slid(mu):  # the physics alone for 0.5 s, the robot's PD holding its stance
        e = make_env(task=task, num_envs=1)
        e._set_load_floor_friction(0, mu)
        sim, start = e.ctrl.sim, e.load_xy()[0].copy()
        sim.qvel[:, e.load_dof] = 0.6
        sim.step(np.tile(e.ctrl.default_q + e.ctrl.q_gravity_offset, (1, 1)), int(round(0.5 / sim.models[0].opt.timestep)))
        return float(np.linalg.norm(sim.qpos[0, e.load_qpos:e.load_qpos + 2] - start))

    low, high = slid(0.3), slid(0.9)
    assert low > 1.8 * high  # v^2 / (2 mu g): 0.061 m against 0.020 m
