"""NavLoad evaluation figures: Wilson intervals against known values, the per-radius metrics on hand-built
attempts, and a warm-started explicit-PD batch that steps exactly as plain mj_step."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from conftest import others_unshifted_by_restarts
from hilma.eval.navload import AttemptEnd, _attempt_row, precision_table, radius_key, summarize
from hilma.eval.stats import wilson_interval
from hilma.envs.navload import Episode
from hilma.spec.suite import NavLoadSuite


@pytest.mark.parametrize("k, n, low, high", [
    (0, 10, 0.0, 0.2775),  # Wilson's interval for 0/10 (textbook value 0-27.8%)
    (10, 10, 0.7225, 1.0),
    (5, 10, 0.2366, 0.7634),
    (22, 24, 0.7420, 0.9769),
    (81, 263, 0.2553, 0.3662),  # Newcombe (1998), Table I's example 81/263
])
def test_wilson_interval_known_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-4) and hi == pytest.approx(high, abs=5e-4)


def test_wilson_interval_edges():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def _info(n, **fields):
    base = {"fell": np.zeros(n, bool), "entered": np.zeros(n, bool), "at_rest": np.zeros(n, bool),
            "final_dist": np.zeros(n), "entry_time_s": np.full(n, np.nan), "elapsed_s": np.full(n, 30.0),
            "path_len_m": np.ones(n)}
    base.update({k: np.asarray(v) for k, v in fields.items()})
    return base


def test_per_radius_success_on_hand_built_attempts():
    suite = NavLoadSuite(name="s", goals_relative_to_load_m=((1.0, 0.0),), attempts_per_goal=5)
    item = (Episode((0.0, 0.0, 0.0), (1.0, 0.0), (2.0, 0.0)), 0, 0)
    # 0: at rest 0.1 m from the goal; 1: at rest 0.2 m; 2: entered the disc, then pushed out and still moving
    # at the timeout; 3: never entered (at rest at the rim is no success at 0.3); 4: fell inside the disc.
    info = _info(5, entered=[True, True, True, False, True], at_rest=[True, True, False, True, True],
                 final_dist=[0.1, 0.2, 0.25, 0.61, 0.05], entry_time_s=[10.0, 12.0, 8.0, np.nan, 5.0],
                 fell=[False, False, False, False, True])
    rows = [_attempt_row(suite, item, AttemptEnd.from_info(info, i), [[0, 0, 1, 0]]) for i in range(5)]
    assert [r["success"] for r in rows] == [True, True, True, False, False]
    assert [r[radius_key(0.3)] for r in rows] == [True, True, False, False, False]
    assert [r[radius_key(0.15)] for r in rows] == [True, False, False, False, False]
    out = summarize(suite, rows)
    assert out["attempts"] == 5 and out["falls"] == 1
    assert out["success_rate"] == 0.6 and out[radius_key(0.3)] == 0.4 and out[radius_key(0.15)] == 0.2
    assert out["avg_time_s"] == pytest.approx(10.0)  # the three entries (10, 12, 8); the fall's is not counted
    assert out["final_dist_median_m"] == pytest.approx(0.2)
    assert out["final_dist_p90_m"] == pytest.approx(np.percentile([0.1, 0.2, 0.25, 0.61, 0.05], 90))
    lo, hi = wilson_interval(2, 5)
    assert (out[f"{radius_key(0.3)}_ci_low"], out[f"{radius_key(0.3)}_ci_high"]) == (lo, hi)
    table = precision_table([{"policy": "p", "domain": "d", **out}])
    assert "| p | d | 3/5 (60%," in table and "2/5 (40%" in table and "0.20 / " in table


def _gazebo_like_pd_sim(n: int, warmstart: str, threads: int):
    from hilma.envs.navload import NavLoadDomain
    from hilma.sim.explicit_pd import ExplicitPDSim
    from hilma.sim.robot import robot_index
    from hilma.sim.scene import build_scene
    from hilma.spec.catalog import load_suite
    from hilma.spec.robot import RobotSpec

    suite = load_suite("gazebo-like")
    assert suite.sim.warmstart == "carried"
    robot = RobotSpec()
    m = build_scene(robot, suite.sim, (NavLoadDomain.from_suite(suite).load_object(),), actuation="motor")
    idx = robot_index(m, robot)
    sim = ExplicitPDSim(m, n, threads=threads, kp=robot.kp_nm_per_rad, kd=robot.kd_nms_per_rad,
                        torque_limit=np.asarray(robot.torque_limit_nm), zero_torque_speed=None,
                        joint_qpos=idx.joint_qpos, joint_dof=idx.joint_dof, warmstart=warmstart)
    qpos = sim.qpos.copy()
    qpos[:, :2] += np.random.default_rng(0).normal(0, 0.01, (n, 2))
    sim.reset(None, qpos)
    return sim, robot, idx


@pytest.mark.parametrize("threads", [1, 2])
def test_carried_warmstart_steps_as_plain_mj_step(threads):
    """A batch of explicit-PD envs with the warmstart carried is bit-identical to mj_step on each env's own
    MjData, on one worker thread or split over two; with the cold warmstart of one rollout call per physics step
    it is not (the check can fail)."""
    drift = {}
    for warmstart in ("carried", "cold"):
        sim, robot, idx = _gazebo_like_pd_sim(3, warmstart, threads)
        limit = np.asarray(robot.torque_limit_nm)
        plain = []
        for i in range(3):
            d = mujoco.MjData(sim.models[i])
            mujoco.mj_setState(sim.models[i], d, sim.state[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
            plain.append(d)
        targets = np.tile(np.asarray(robot.default_joint_pos_rad), (3, 1))
        for _ in range(300):
            sim.step(targets, 1)
            for d, m_i in zip(plain, sim.models):
                q, dq = d.qpos[idx.joint_qpos], d.qvel[idx.joint_dof]
                d.ctrl[:] = np.clip(robot.kp_nm_per_rad * (targets[0] - q) - robot.kd_nms_per_rad * dq, -limit, limit)
                mujoco.mj_step(m_i, d)
        drift[warmstart] = max(np.abs(sim.qpos[i] - plain[i].qpos).max() for i in range(3))
        sim.close()
    assert drift["carried"] == 0.0 and drift["cold"] > 0.0, drift


@pytest.mark.parametrize("warmstart", ["carried", "cold"])
def test_a_held_env_keeps_its_state_and_the_others_step_as_without_it(warmstart):
    """What an evaluation does with an attempt that ended: hold() freezes that env's state and sensordata, the
    other envs step bit-identically to a batch where it runs on, and release lets it run again."""
    free, robot, _ = _gazebo_like_pd_sim(3, warmstart, 2)
    held, _, _ = _gazebo_like_pd_sim(3, warmstart, 2)
    targets = np.tile(np.asarray(robot.default_joint_pos_rad), (3, 1))
    targets[:, 0] += 0.2  # the legs move, so a stepped env's state changes
    for sim in (free, held):
        sim.step(targets, 20)
    held.hold(1)
    frozen, frozen_sensors = held.state[1].copy(), held.sensordata[1].copy()
    for sim in (free, held):
        sim.step(targets, 20)
    assert np.array_equal(held.state[1], frozen) and np.array_equal(held.sensordata[1], frozen_sensors)
    assert not np.array_equal(free.state[1], frozen)
    assert np.array_equal(held.state[[0, 2]], free.state[[0, 2]])
    held.hold(1, False)
    held.step(targets, 1)
    assert not np.array_equal(held.state[1], frozen)
    for sim in (free, held):
        sim.close()


def test_near_goal_term_on_hand_built_distances():
    from hilma.envs import navload_terms as terms

    s = terms.NavLoadState(load_goal_dist=np.array([0.0, 0.2, 0.4]), prev_load_goal_dist=np.zeros(3),
                           robot_load_dist=np.zeros(3))
    np.testing.assert_allclose(terms.near_goal(s, sigma_m=0.2), [1.0, np.exp(-1.0), np.exp(-4.0)])
    from hilma.spec.tasks.navload import NavLoadTask

    task = NavLoadTask(rewards={"near_goal": {"weight": 1.0, "params": {"sigma_m": 0.2}}})
    assert set(task.rewards) == {"move_load", "close_load", "near_goal"}  # added to the paper's, not replacing
    with pytest.raises(ValueError, match="sigma_m"):
        NavLoadTask(rewards={"near_goal": {"weight": 1.0, "params": {"sigma": 0.2}}})


@pytest.mark.parametrize("protocol", [True, False])
def test_an_attempt_does_not_depend_on_the_attempts_beside_it(protocol):
    """The evaluation protocol's envs (fixed starts) draw every random number (load noise, proprioception noise,
    starts) from streams of their own: env 1 restarting twice (as an attempt that ended and runs on) or being
    held leaves envs 0 and 2 stepping exactly the same. In training (sampled starts, one stream for the batch)
    the restarts shift the others' noise (the check can fail)."""
    from hilma.eval.navload import protocol_episodes
    from hilma.eval.policy_ref import controller_of, load_controller
    from hilma.envs.navload import NavLoadDomain, make_navload_env
    from hilma.spec.catalog import load_suite
    from hilma.store import ArtifactStore, pretrained_dir, read_job_spec, read_result

    base = read_result(pretrained_dir("navload_base"))
    spec = read_job_spec(base.path)
    suite = load_suite("real-like")
    episodes = [e for e, _, _ in protocol_episodes(suite)][:3] if protocol else None
    controller = load_controller(controller_of(base, ArtifactStore(pretrained_dir("navload_base").parent)))

    def step(env):
        obs, *_ = env.step(np.zeros((3, env.act_dim)))
        return np.concatenate([obs[[0, 2]].ravel(), env.ctrl.sim.state[[0, 2]].ravel()])

    def make():
        env = make_navload_env(spec, controller, NavLoadDomain.from_suite(suite), spec.stage.task,
                               spec.stage.observation, num_envs=3, episodes=episodes, end_at_rest=True)
        env.reset()
        return env

    assert others_unshifted_by_restarts(make, step, steps=6, restart_at=(1, 3)) == protocol


def test_the_real_like_load_slides_on_its_own_floor_friction():
    """real-like's load meets the floor at 0.35 (an explicit pair; the larger-of-the-pair rule would give the floor's
    0.8), the robot's feet keep 0.8; gazebo-like's load keeps MuJoCo's rule."""
    from hilma.envs.navload import NavLoadDomain
    from hilma.sim.scene import build_scene
    from hilma.spec.catalog import load_suite
    from hilma.spec.robot import RobotSpec

    real = NavLoadDomain.from_suite(load_suite("real-like"))
    assert real.load_object().floor_friction == 0.35
    assert NavLoadDomain.from_suite(load_suite("gazebo-like")).load_object().floor_friction is None
    m = build_scene(RobotSpec(), real.sim, [real.load_object()])
    assert m.npair == 1 and m.pair_friction[0, 0] == 0.35
    assert {m.pair_geom1[0], m.pair_geom2[0]} == {m.geom("floor").id, m.geom("load_geom").id}
    assert m.geom("floor").friction[0] == 0.8
