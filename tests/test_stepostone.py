"""The StepOStone planner: the env's observation groups and their layout, Table II's counts (stones passed, hit,
avoided) on synthetic trajectories and a hand-placed contact, the GRU's memory reset at episode ends through the env
and rsl-rl's runner, the env's exact state round trip, the registry and the spec's compilation."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from conftest import SPECS, others_unshifted_by_restarts
from hilma.compile import compile_experiment, spaces
from hilma.envs import stepostone_terms as terms
from hilma.envs.stepostone import StepOStoneDomain, make_stepostone_env
from hilma.envs.stepostone_course import (Stones, add_stones, far_faces, nearest_stone, passed_now, place_stones,
                                          stone_geoms, stones_in_contact)
from hilma.eval.policy_ref import load_controller
from hilma.eval.stepostone import report_table, summarize, trial_counts
from hilma.registry import planner_task_for_suite, task_entry
from hilma.sim.scene import build_scene_spec, home_qpos
from hilma.spec.catalog import load_experiment
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.store import pretrained_dir


@pytest.fixture(scope="module")
def graph():
    exp, suites = load_experiment(SPECS / "stepostone.yaml")
    return compile_experiment(exp, suites)


@pytest.fixture(scope="module")
def controller():
    return load_controller(pretrained_dir("go1_trot"))


def _env(spec, controller, n=2, **options):
    st = spec.stage
    return make_stepostone_env(spec, controller, StepOStoneDomain.training(spec.sim), st.task, st.observation, n,
                               **options)


# ---------------------------------------------------------------- the env's observation


def test_observation_groups_and_state_layout(graph, controller):
    spec = graph.job("stepostone_planner").spec
    env = _env(spec, controller)
    task, obs = spec.stage.task, spec.stage.observation
    assert env.obs_layout.blocks == tuple(spaces.planner_common_blocks(obs) + task.observation_blocks())
    assert [b for b, _ in task.observation_blocks()] == ["command", "course_offset", "base_lin_vel"]
    groups = env.get_observations()
    assert groups["policy"].shape == (2, env.obs_layout.size) == (2, 14)
    assert groups["depth"].shape == (2, 1, 29, 43) and groups["depth"].dtype == torch.float32
    assert groups["privileged"].shape == (2, env.critic_layout.size) == (2, 10)
    s = env.obs_layout.slices()
    state = groups["policy"].numpy()
    # at the start: facing along the course, on its line, the commanded speed
    np.testing.assert_allclose(state[:, s["command"]][:, 0], task.forward_speed_m_s)
    np.testing.assert_allclose(state[:, s["command"]][:, 2], 1.0, atol=1e-3)
    np.testing.assert_allclose(state[:, s["course_offset"]], 0.0, atol=0.02)
    depth = groups["depth"].numpy()
    assert depth.min() >= 0 and depth.max() <= 1 and depth[0].std() > 0.01
    priv = groups["privileged"].numpy()
    first = env.stones_of(0)
    np.testing.assert_allclose(priv[0, 0], first.centre_xy[0, 0] - env.ctrl.sim.qpos[0, 0], atol=1e-5)
    # each env's model holds its own course, and the camera sees it: another course, another image
    assert not np.allclose(env.stones_of(0).centre_xy, env.stones_of(1).centre_xy)
    assert not np.allclose(depth[0], depth[1])
    env.close()


def test_state_only_planner_has_no_depth_group(graph, controller):
    env = _env(graph.job("stepostone_state_only").spec, controller, n=1)
    assert set(env.get_observations().keys()) == {"policy", "privileged"} and env.cameras == []
    env.close()


def test_env_state_round_trip_is_exact(graph, controller, tmp_path):
    from test_exact_resume import same

    spec = graph.job("stepostone_planner").spec
    short = spec.stage.task.model_copy(update={"episode_length_s": 1.0})
    spec = spec.model_copy(update={"stage": spec.stage.model_copy(update={"task": short})})
    g = np.random.default_rng(1)
    actions = [g.uniform(-1, 1, size=(2, 17)) for _ in range(10)]
    a = _env(spec, controller, randomization=spec.stage.randomization)
    for x in actions[:5]:
        a.advance(x)
    torch.save(a.state_dict(), tmp_path / "env.pt")
    b = _env(spec, controller, randomization=spec.stage.randomization, seed=7)
    b.load_state_dict(torch.load(tmp_path / "env.pt", weights_only=True))
    ends = 0
    for x in actions[5:]:
        ra, ta, ua, _ = a.advance(x)
        rb, tb, ub, _ = b.advance(x)
        oa, ob = a.get_observations(), b.get_observations()
        assert same([ra, ta, ua, *[oa[k].numpy() for k in oa.keys()]],
                    [rb, tb, ub, *[ob[k].numpy() for k in oa.keys()]]) == []
        ends += int((ta | ua).sum())
    assert ends > 0  # through episode ends: new courses drawn after the restore too
    assert same(a.state_dict(), b.state_dict()) == []
    a.close(), b.close()


def test_the_planner_walks_at_the_commanded_speed_along_the_course(graph, controller):
    """forward_speed_fixed: the controller's forward command is the task's speed whatever the planner asks, so a
    planner cannot stand before the stones; course_steering: the lateral speed and yaw rate steer back toward the
    course's line and heading, whatever the planner's last three action numbers say (its swing feet stay its own)."""
    spec = graph.job("stepostone_planner").spec
    task = spec.stage.task
    env = _env(spec, controller)
    env.ctrl.sim.qpos[0, 1] += 0.05  # env 0 left of the line; env 1 on it
    action = np.zeros((2, spaces.planner_action_layout().size))
    action[:, 14], action[:, 15], action[:, 16] = -1.0, 1.0, 1.0  # full reverse, full left, full left turn
    steer = env.steering_command()
    assert steer[0, 0] == pytest.approx(-task.steering_gain_lateral * env.course_offset()[0])
    env.advance(action)
    assert env.ctrl.command[:, 0] == pytest.approx(task.forward_speed_m_s)
    assert env.ctrl.command[:, 1:] == pytest.approx(steer)  # the command set at the step's start
    assert env.ctrl.command[0, 1] < -0.05 and abs(env.ctrl.command[1, 1]) < 0.05  # back to the line, not left
    assert (np.abs(env.ctrl.command[:, 2]) < 0.2).all()  # no full-left turn
    free = task.model_copy(update={"course_steering": False})
    env2 = make_stepostone_env(spec, controller, StepOStoneDomain.training(spec.sim), free, spec.stage.observation, 2)
    env2.advance(action)
    assert (env2.ctrl.command[:, 1] == pytest.approx(env2.ctrl.cmd_high[1])) and (env2.ctrl.command[:, 2] > 0.9).all()
    env.close(), env2.close()


def test_an_episode_ends_when_the_base_leaves_the_course(graph, controller):
    """StepOStoneTask.course_half_width_m: a base beyond it across the course ends its episode (terminated, not a
    fall), and the evaluation's trial row says so; one on the line walks on."""
    spec = graph.job("stepostone_planner").spec
    env = _env(spec, controller)
    env.ctrl.sim.qpos[0, 1] += spec.stage.task.course_half_width_m + 0.1  # env 0 beside the course
    _, terminated, truncated, info = env.advance(np.zeros((2, spaces.planner_action_layout().size)))
    assert list(info["left_course"]) == [True, False] and list(terminated) == [True, False]
    assert not info["fell"].any() and not truncated.any()
    assert abs(info["base_xy"][0, 1]) > spec.stage.task.course_half_width_m  # where it ended, before the restart
    assert abs(env.ctrl.sim.qpos[0, 1]) < 0.05  # restarted on the line
    env.close()


def test_a_hit_stone_is_knocked_down_once_and_stays_down_through_a_restore(graph, controller, tmp_path):
    """knock_down_hit_stones: a tall stone right before the front feet is hit by the nominal swing, counted once and
    taken off the course (parked: out of the physics and the depth image); the robot walks on over where it stood.
    An env restored from a checkpoint has it off its course too; with knock-down off the stone stays."""
    spec = graph.job("stepostone_planner").spec
    stones = Stones(centre_xy=np.array([[0.3, 0.0], [3.0, 0.0]]), yaw=np.zeros(2),
                    half_size=np.array([[0.02, 0.25, 0.05], [0.02, 0.25, 0.05]]))
    zero = np.zeros((1, spaces.planner_action_layout().size))

    def walk(task, steps=12, **options):
        env = make_stepostone_env(spec, controller, StepOStoneDomain.training(spec.sim), task, spec.stage.observation,
                                  1, **options)
        env._set_course(0, stones)
        for _ in range(steps):
            env.advance(zero)
        return env

    env = walk(spec.stage.task)
    geoms = stone_geoms(env.ctrl.sim.models[0])
    assert np.isnan(env.hit_at_s[0]).all()  # hit times are the evaluation's (count_stones)
    assert env.hit[0, :2].tolist() == [True, False] and env.passed[0, 0]
    assert env.ctrl.sim.models[0].geom_pos[geoms[0], 0] > 100 and env.ctrl.sim.models[0].geom_pos[geoms[1], 0] == 3.0
    assert env.along()[0] > 0.6  # walked on past it
    torch.save(env.state_dict(), tmp_path / "env.pt")
    restored = _env(spec, controller, n=1)
    restored.load_state_dict(torch.load(tmp_path / "env.pt", weights_only=True))
    np.testing.assert_array_equal(restored.ctrl.sim.models[0].geom_pos[geoms], env.ctrl.sim.models[0].geom_pos[geoms])
    counted = walk(spec.stage.task, count_stones=True)  # the evaluation's: when each stone was hit
    assert 0 < counted.hit_at_s[0, 0] < 0.5 and np.isnan(counted.hit_at_s[0, 1])  # met within the first 0.3 m
    assert counted.hit[0].tolist()[:2] == env.hit[0].tolist()[:2]
    standing = walk(spec.stage.task.model_copy(update={"knock_down_hit_stones": False}))
    assert standing.ctrl.sim.models[0].geom_pos[geoms[0], 0] == pytest.approx(0.3)
    env.close(), restored.close(), standing.close(), counted.close()


@pytest.mark.parametrize("protocol", [True, False])
def test_a_trial_does_not_depend_on_the_trials_beside_it(graph, controller, protocol):
    """The evaluation protocol's envs (fixed courses) draw the depth camera's noise and missing pixels and the
    controller env's numbers from streams of their own: env 1 restarting twice (as after a fall) or being held
    leaves envs 0 and 2 stepping and seeing exactly the same, with the gazebo-like suite's noisy camera. Without
    the fixed courses (training: one stream for the batch) the restarts shift the others' noise (the check can
    fail)."""
    from hilma.eval.stepostone import course_seeds
    from hilma.spec.catalog import load_suite

    spec = graph.job("stepostone_planner").spec
    suite = load_suite("stepostone-gazebo-like")
    domain = StepOStoneDomain.of_suite(suite, spec)
    assert domain.depth_noise_std_m > 0
    seeds = course_seeds(suite)[:3] if protocol else None
    action = torch.zeros(3, spaces.planner_action_layout().size)

    def step(env):
        obs, *_ = env.step(action)
        return np.concatenate([obs["policy"][[0, 2]].numpy().ravel(), obs["depth"][[0, 2]].numpy().ravel(),
                               env.ctrl.sim.state[[0, 2]].ravel()])

    def make():
        return make_stepostone_env(spec, controller, domain, spec.stage.task, spec.stage.observation, 3,
                                   course_seeds=seeds)

    assert others_unshifted_by_restarts(make, step, steps=4, restart_at=(0, 2)) == protocol


def test_gru_memory_resets_at_episode_ends_through_env_and_runner(graph, controller):
    from hilma.learn.depth_gru import DepthGRUModel
    from hilma.learn.ppo import HilmaOnPolicyRunner, train_config, with_depth_actor

    spec = graph.job("stepostone_planner").spec
    short = spec.stage.task.model_copy(update={"episode_length_s": 0.5})  # two planner steps
    spec = spec.model_copy(update={"stage": spec.stage.model_copy(update={"task": short})})
    env = _env(spec, controller, n=3)
    env.episode_length_buf = torch.tensor([1, 0, 1])  # envs 0 and 2 end at the first step
    runner = HilmaOnPolicyRunner(env, with_depth_actor(train_config(spec.stage.algorithm, 100, True)),
                                 log_dir=None, device="cpu")
    actor = runner.alg.actor
    assert isinstance(actor, DepthGRUModel) and actor.image_group == "depth"
    with torch.inference_mode():  # as rsl-rl's rollout
        actions = runner.alg.act(env.get_observations())
        assert actor.get_hidden_state().abs().sum(-1).min() > 0
        obs, rewards, dones, extras = env.step(actions)
        assert dones.tolist() == [1, 0, 1]
        runner.alg.process_env_step(obs, rewards, dones, extras)
        h = actor.get_hidden_state()
    assert torch.all(h[:, [0, 2]] == 0) and h[:, 1].abs().sum() > 0
    env.close()


# ---------------------------------------------------------------- Table II's counts


def _course() -> Stones:
    """Three stones across the course at x = 1, 2, 3 (0.04 m wide), the last one turned 90 degrees (0.4 m long
    along the course then)."""
    return Stones(centre_xy=np.array([[1.0, 0.0], [2.0, 0.05], [3.0, 0.0]]), yaw=np.array([0.0, 0.0, math.pi / 2]),
                  half_size=np.array([[0.02, 0.2, 0.04], [0.02, 0.2, 0.04], [0.02, 0.2, 0.04]]))


def test_far_faces_follow_each_stones_turn():
    np.testing.assert_allclose(far_faces(_course(), np.zeros(2), 0.0), [1.02, 2.02, 3.2])
    np.testing.assert_allclose(far_faces(_course(), np.array([0.0, 0.0]), math.pi / 2)[:2], [0.2, 0.25])


def test_stones_passed_and_hit_on_a_synthetic_trajectory():
    far = far_faces(_course(), np.zeros(2), 0.0)[None]
    hind = [0.0, 0.9, 1.01, 1.5, 2.1, 3.1, 2.9]  # the hind feet reach 3.1 m, never past the turned stone's 3.2 m
    passed = np.zeros((1, 3), dtype=bool)
    for x in hind:
        passed |= passed_now(np.array([x]), far)
    assert passed.tolist() == [[True, True, False]]
    hit = np.array([False, True, True])  # the second and third stones were touched (the third not passed: met)
    row = trial_counts(hit, passed[0])
    assert row == {"stones_passed": 2, "stones_hit": 2, "stones_met": 3, "hit_pct": pytest.approx(200 / 3),
                   "avoided_pct": pytest.approx(100 / 3)}
    assert trial_counts(np.array([False, True, False]), passed[0])["avoided_pct"] == pytest.approx(50.0)
    assert trial_counts(np.zeros(3, bool), np.zeros(3, bool))["avoided_pct"] is None
    rows = [{**trial_counts(np.array([False, True, False]), passed[0]), "fell": False, "met_hit": [False, True],
             "trial": 0},
            {**trial_counts(np.zeros(3, bool), passed[0]), "fell": True, "met_hit": [False, False], "trial": 1}]
    out = summarize(rows)
    assert out["stones_passed_mean"] == 2.0 and out["stones_hit_mean"] == 0.5 and out["avoided_pct"] == 75.0
    assert out["falls"] == 1 and out["met_not_hit_rate_successes"] == 3 and out["met_not_hit_rate_ci_low"] < 0.75
    table = report_table([{**out, "policy": "p", "suite": "stepostone", "domain": "train"}])
    assert "| p | stepostone | train | **average** | 2.0 | 0.5 | 25.0 | 75.0 | 1/2 |" in table
    # Table II's own trials: 22 / 20 / 19 / 19 passed, 2 / 3 / 2 / 3 hit -> 87.5% avoided (1 - 10 / 80)
    paper = [{"stones_passed": p, "stones_hit": h, "stones_met": p, "avoided_pct": 100 - 100 * h / p,
              "fell": False, "met_hit": [True] * h + [False] * (p - h), "trial": k}
             for k, (p, h) in enumerate([(22, 2), (20, 3), (19, 2), (19, 3)])]
    assert summarize(paper)["avoided_pct"] == pytest.approx(87.5)


def test_a_contact_is_attributed_to_its_stone():
    robot = RobotSpec()
    spec = build_scene_spec(robot, SimSpec())
    add_stones(spec, 3, robot)
    model = spec.compile()
    course = _course()
    place_stones(model, course)
    data = mujoco.MjData(model)
    stone_of_geom = np.full(model.ngeom, -1)
    stone_of_geom[stone_geoms(model)] = np.arange(3)
    data.qpos[:] = home_qpos(model, robot)
    data.qpos[:3] = [2.0, 0.0, 0.1]  # the trunk down onto the second stone
    mujoco.mj_forward(model, data)
    assert stones_in_contact(data, stone_of_geom).tolist() == [1]
    data.qpos[:3] = [0.0, 0.0, 1.0]
    mujoco.mj_forward(model, data)
    assert stones_in_contact(data, stone_of_geom).tolist() == []
    assert nearest_stone(np.array([[2.9, 0.3], [0.5, 0.0]]), course).tolist() == [2]


def test_reward_is_the_three_terms():
    s = terms.StepOStoneState(touched=np.array([True, False]), stepped=np.array([False, False]),
                              progress_m=np.array([0.1, 0.5]), commanded_m=0.1)
    np.testing.assert_allclose(terms.progress(s), [1.0, 1.0])
    np.testing.assert_allclose(0.7 * terms.no_leg_contact(s) + 0.3 * terms.no_stepping(s), [0.3, 1.0])


# ---------------------------------------------------------------- registry and compilation


def test_registry_entry_and_suites():
    e = task_entry("stepostone")
    assert e.learners == ("ppo",) and e.unsupported("ppo") is None and "built: ppo" in e.unsupported("droq")
    assert e.env_class().__name__ == "StepOStoneEnv" and e.terms().REWARD_TERMS is terms.REWARD_TERMS
    assert planner_task_for_suite("stepostone") is e
    assert e.job("run_planner_job").__module__ == "hilma.run.jobs.stepostone"
    assert e.evaluate().__name__ == "evaluate_stepostone"


def test_spec_compiles_the_depth_planner_its_ablation_and_table_ii(graph):
    assert [j.kind for j in graph.jobs] == ["train_controller", "train_planner", "train_planner", "evaluate"]
    depth, state = graph.job("stepostone_planner"), graph.job("stepostone_state_only")
    assert depth.env.observation["depth"]["shape"] == [1, 29, 43] and "depth" not in state.env.observation
    assert depth.spec.stage.algorithm.actor_hidden == (64, 32) and depth.hash != state.hash
    assert graph.job("controller").hash == "0f093d17fde1"  # pretrained:go1_trot's, cached
    ev = graph.job("evaluate").spec
    assert set(ev.suites) == {"stepostone", "stepostone-16", "stepostone-gazebo-like"}
    gz = ev.suites["stepostone-gazebo-like"]
    assert gz.physics.explicit_pd and gz.physics.depth_missing_prob > 0 and gz.trials == 4
    cam = StepOStoneDomain.of_suite(gz, depth.spec).camera(depth.spec.stage.observation.depth)
    assert cam.noise_std_m == gz.physics.depth_noise_std_m and cam.missing_prob == gz.physics.depth_missing_prob


def test_the_video_draws_a_hit_stone_knocked_down_from_the_step_that_hit_it():
    """The video's stones are decorations: standing until the row the evaluation recorded for its hit, then lying
    on its side just beyond where it stood (its height along the course), in the hit colour; where the task keeps hit
    stones standing, they stand in that colour."""
    from hilma.eval.stepostone_video import HIT_RGBA, FilmedTrial, StepOStoneDecorations, stone_geoms_at
    from hilma.envs.stepostone_course import STONE_RGBA

    course = _course()
    standing = stone_geoms_at(course, np.zeros(3, bool))
    assert [g.pos for g in standing][0] == pytest.approx((1.0, 0.0, 0.04)) and standing[0].rgba == STONE_RGBA
    assert standing[0].size == pytest.approx((0.02, 0.2, 0.04))
    trial = FilmedTrial(index=0, qpos=np.zeros((10, 19)), depth=[], outcome="", stones=course,
                        hit_row=np.array([-1, 4, -1]))
    deco = StepOStoneDecorations(title="t", trial=trial, dt_s=0.02, floor=[])
    assert deco.hit(3).tolist() == [False, False, False] and deco.hit(4).tolist() == [False, True, False]
    fallen = stone_geoms_at(course, deco.hit(9))[1]
    assert fallen.rgba == HIT_RGBA and fallen.size == pytest.approx((0.04, 0.2, 0.02))
    assert fallen.pos == pytest.approx((2.06, 0.05, 0.02))  # tipped forward: centre + (half width + half height)
    kept = stone_geoms_at(course, deco.hit(9), knocked_down=False)[1]
    assert kept.rgba == HIT_RGBA and kept.pos == pytest.approx((2.0, 0.05, 0.04))


def test_the_policy_contract_says_what_the_task_sets_of_the_command():
    """A deployment must set what the env set: the forward speed, and the steering with its gains and signs."""
    from hilma.run.jobs.stepostone import _action_to_goal

    from hilma.spec.tasks.stepostone import StepOStoneTask

    task = StepOStoneTask()
    text = _action_to_goal(task)
    assert "vx is then set to 0.4 m/s" in text and "-2.0 x the base's offset left of the course's line" in text
    free = _action_to_goal(task.model_copy(update={"course_steering": False, "forward_speed_fixed": False}))
    assert "vx is then" not in free and "vy" not in free.split("frozen controller")[1]


def test_the_nominal_gait_row_is_a_zero_residual_at_the_tasks_speed(graph, controller):
    """NominalGait's action maps (through the env's own GoalMap) onto a zero Bezier residual and the task's forward
    speed, not onto the ranges' middles the action's zero would give (p0_x and p2_x are asymmetric)."""
    from tensordict import TensorDict

    from hilma.eval.stepostone import NominalGait

    spec = graph.job("stepostone_state_only").spec
    env = _env(spec, controller, n=3)
    try:
        action = NominalGait(spec, spec.stage.task)(TensorDict({}, batch_size=[3])).numpy()
        pairs, cmd = env.action_to_goal(action)
        middles, _ = env.action_to_goal(np.zeros_like(action))
    finally:
        env.close()
    assert action.shape == (3, 17) and np.abs(action).max() <= 1.0
    np.testing.assert_allclose(pairs, 0.0, atol=1e-6)
    np.testing.assert_allclose(cmd, [[spec.stage.task.forward_speed_m_s, 0.0, 0.0]] * 3, atol=1e-6)
    assert np.abs(middles).max() > 0.01  # the zero action is not the nominal gait


def test_the_nominal_gait_row_is_asked_for_stepostone_evaluations_only(graph):
    from hilma.errors import HilmaUserError

    assert graph.job("evaluate").spec.stage.nominal_gait_row
    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", ["stages.evaluate.nominal_gait_row=true"])
    with pytest.raises(HilmaUserError, match="nominal_gait_row is a row of StepOStone evaluations.*navload"):
        compile_experiment(exp, suites)
