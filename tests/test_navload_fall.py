"""NavLoad falls over the shipped controller (pretrained:go1_trot): a robot written into a fallen state ends its
planner episode as terminated with info["fell"], gets no reward and no success, restarts, and leaves the other
envs of the batch alone. And a training episode with end_at_rest ends as an evaluation attempt does."""

from __future__ import annotations

import dataclasses
from functools import partial

import numpy as np
import pytest
import torch

from conftest import ROOT, SPECS
from hilma.envs.frames import quat_to_rpy
from hilma.envs.navload import Episode, NavLoadEnv
from hilma.spec.observation import NoiseSpec

CONTROLLER = ROOT / "artifacts" / "pretrained" / "go1_trot"
ZERO = np.zeros((2, 17))  # mid-range residuals and command
EPISODES = [Episode((0.0, 0.0, 0.0), (1.0, 0.0), (1.0, 2.0)), Episode((0.0, 0.0, 0.3), (1.0, 0.0), (2.0, 0.0)),
            Episode((0.0, 0.0, 0.0), (1.0, 0.0), (1.0, -2.0))]  # envs 0 and 1 start the first two; a restart the third

pytestmark = pytest.mark.skipif(not CONTROLLER.exists(), reason="pretrained:go1_trot is not shipped in this checkout")


@pytest.fixture(scope="module")
def factory():
    """NavLoadEnv(**kw) over the shipped controller, as the base planner job builds it (its training sim), with
    the controller's observation noise off: the noise draws share one RNG across envs, so without it an env's
    trajectory depends on the other envs' resets only through physics (none) and the test can demand bit-equality."""
    from hilma.compile import compile_experiment
    from hilma.envs.navload import NavLoadDomain, make_navload_env
    from hilma.eval.policy_ref import load_controller
    from hilma.spec.catalog import load_experiment

    torch.set_num_threads(1)
    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml")
    spec = compile_experiment(exp, suites).job("base_planner").spec
    task = spec.stage.task
    policy, controller = load_controller(CONTROLLER)
    quiet = controller.stage.observation.model_copy(
        update={"noise": NoiseSpec(attitude_rad=0, ang_vel_rad_s=0, joint_pos_rad=0, joint_vel_rad_s=0)})
    controller = controller.model_copy(update={"stage": controller.stage.model_copy(update={"observation": quiet})})
    return partial(make_navload_env, spec=spec, controller=(policy, controller),
                   domain=NavLoadDomain.named("train", spec, task), task=task, observation=spec.stage.observation)


def record_controller_steps(env: NavLoadEnv) -> list[dict]:
    """Wrap the controller's step: per controller step, its dones, termination counts and trunk contact."""
    log, step = [], env.ctrl.step

    def wrapped(actions):
        out = step(actions)
        terms = {k.split("/")[1]: float(v) for k, v in out[3]["log"].items() if k.startswith("Episode_Termination/")}
        log.append({"done": out[2].numpy().copy(), "terms": terms, "trunk_contact": env.ctrl.trunk_contact.copy()})
        return out

    env.ctrl.step = wrapped
    return log


def write_state(env: NavLoadEnv, i: int, edit) -> None:
    """Set env i's qpos (edited in place by `edit(qpos_row, env)`) through the sim's reset, as resets do."""
    row = env.ctrl.sim.qpos[i].copy()
    edit(row, env)
    env.ctrl.sim.reset([i], row[None])


def on_its_side(q, env):
    q[2], q[3:7] = 0.2, (np.cos(0.8), np.sin(0.8), 0.0, 0.0)  # roll 1.6 rad


def upside_down(q, env):
    q[2], q[3:7] = 0.3, (0.0, 1.0, 0.0, 0.0)  # roll pi


def crouched_too_low(q, env):  # upright, legs folded, base at 11.5 cm (< 12 cm): standing, but too low
    q[2] = 0.115
    q[env.ctrl.index.joint_qpos] = np.tile([0.0, 1.2, -2.7], 4)


def load_on_its_back(q, env):  # the 1.5 kg load dropped from 3 mm onto the trunk of an upright robot
    a = env.load_qpos
    q[a:a + 3] = (q[0], q[1], 0.295 + 0.06 + 0.075 + 0.003)


@pytest.mark.parametrize("fall, term", [(on_its_side, "tilt"), (upside_down, "tilt"),
                                        (crouched_too_low, "base_too_low")])
def test_a_fallen_robot_ends_its_episode_and_the_others_carry_on(factory, fall, term):
    env, ref = factory(num_envs=2, episodes=EPISODES), factory(num_envs=2, episodes=EPISODES)  # ref: no fall
    np.testing.assert_array_equal(env.ctrl.sim.qpos, ref.ctrl.sim.qpos)
    ref_obs, ref_reward, ref_term, ref_trunc, ref_info = ref.step(ZERO)
    assert not ref_term.any() and not ref_trunc.any() and not ref_info["fell"].any()

    log = record_controller_steps(env)
    write_state(env, 0, fall)
    obs, reward, terminated, truncated, info = env.step(ZERO)

    # the controller's own termination fired on its first step, in env 0 only
    assert log[0]["done"].tolist() == [1, 0] and log[0]["terms"][term] == 1.0
    assert sum(v for k, v in log[0]["terms"].items() if k != "time_out") == 1.0
    assert not any(s["done"].any() for s in log[1:])
    # ... and the planner env calls it a fall: terminated (not a time-out), no reward, no success
    assert terminated.tolist() == [True, False] and truncated.tolist() == [False, False]
    assert info["fell"].tolist() == [True, False]
    assert reward[0] == 0.0 and reward[1] != 0.0
    assert not info["success"][0]
    # env 0 starts the next episode, standing: counters reset, the third episode's goal, an upright robot
    assert env.steps.tolist() == [0, 1] and env.elapsed_s[0] == 0.0 and info["elapsed_s"][0] > 0.2
    np.testing.assert_array_equal(env.goal[0], EPISODES[2].goal_xy)
    rpy = quat_to_rpy(env.ctrl.sim.qpos[:, 3:7])
    assert np.abs(rpy[0, :2]).max() < 0.1 and env.ctrl.sim.qpos[0, 2] > 0.2
    np.testing.assert_array_equal(obs[0], env.observe()[0])  # the returned observation is the new episode's
    # env 1 is exactly where it is without env 0's fall
    np.testing.assert_array_equal(env.ctrl.sim.qpos[1], ref.ctrl.sim.qpos[1])
    np.testing.assert_array_equal(obs[1], ref_obs[1])
    assert reward[1] == ref_reward[1] and not terminated[1] and not info["fell"][1]
    np.testing.assert_array_equal(env.goal[1], ref.goal[1])


@pytest.mark.parametrize("is_fall", [True, False])
def test_trunk_contact_is_a_fall_only_where_the_domain_says_so(factory, is_fall):
    """Training (True): the controller's base_contact ends the attempt. The gazebo-like suite (False): a load
    resting on the trunk of an upright robot is part of pushing."""
    domain = factory.keywords["domain"]
    env = factory(num_envs=2, episodes=EPISODES, domain=dataclasses.replace(domain, trunk_contact_is_fall=is_fall))
    assert ("base_contact" in env.ctrl.cfg.task.terminations) == is_fall
    assert {"tilt", "base_too_low"} <= set(env.ctrl.cfg.task.terminations)
    log = record_controller_steps(env)
    write_state(env, 0, load_on_its_back)
    _, reward, terminated, _, info = env.step(ZERO)
    assert info["fell"].tolist() == terminated.tolist() == [is_fall, False]
    assert not any(s["trunk_contact"][1] for s in log)
    if is_fall:  # the step that saw the contact reset the env (the readout after it is the new episode's)
        ends = [k for k, s in enumerate(log) if s["done"][0]]
        assert len(ends) == 1 and log[ends[0]]["terms"] == {"base_contact": 1.0, "base_too_low": 0.0, "tilt": 0.0,
                                                            "time_out": 0.0}
        assert reward[0] == 0.0
    else:
        touched = [s["trunk_contact"][0] for s in log]
        assert sum(touched) > 5 and not any(s["done"].any() for s in log)  # it stayed on: contact, no fall
        assert env.ctrl.sim.qpos[0, env.load_qpos + 2] > 0.3  # the load still lies on the robot


def test_a_fall_counts_as_no_success_in_the_protocol(factory, monkeypatch):
    """Both attempts start with the load already in the goal disc; attempt 0's robot is tipped over before its
    first step. Its measures freeze at the fall (the restarted episode's load, also in the disc, does not count),
    and a fall is no success: 1 of 2. Attempt 1 goes on until its load has been at rest for rest_s."""
    from hilma.eval.navload import run_protocol
    from hilma.spec.suite import NavLoadSuite

    class TippedAtStart(NavLoadEnv):
        seen: list = []

        def reset(self):
            obs = super().reset()
            write_state(self, 0, on_its_side)
            return obs

        def step(self, action):
            out = super().step(action)
            TippedAtStart.seen.append(out[4])
            return out

    suite = NavLoadSuite(name="at_goal", goals_relative_to_load_m=((0.0, 0.0),), attempts_per_goal=2)
    monkeypatch.setattr("hilma.envs.navload.NavLoadEnv", TippedAtStart)  # what the env factory builds
    result = run_protocol(factory, lambda obs: np.zeros((len(obs), 17), dtype=np.float32), suite, "zero", "train")
    info = TippedAtStart.seen[0]
    assert info["fell"].tolist() == [True, False] and info["entered"].tolist() == [False, True]
    rows = result["episodes"]
    assert [(r["attempt"], r["fell"], r["success"]) for r in rows] == [(0, True, False), (1, False, True)]
    assert rows[0]["end_time_s"] == round(float(info["elapsed_s"][0]), 2)  # ended on the first planner step
    assert rows[1]["time_s"] == 0.02 and rows[1]["at_rest"] and rows[1]["end_time_s"] >= suite.rest_s
    assert len(TippedAtStart.seen) > 1  # attempt 1 ran on until its load was at rest
    assert result["success_rate"] == 0.5 and result["falls"] == 1
    assert result["avg_time_s"] == rows[1]["time_s"]  # the fallen attempt's time is not averaged in


def test_end_at_rest_ends_training_episodes_as_attempts_end_and_pays_where_the_load_rests(factory):
    from pydantic import ValidationError

    from hilma.spec.reward import term
    from hilma.spec.tasks.navload import NavLoadTask

    near = Episode(robot_xy_yaw=(0.0, 0.0, 0.0), load_xy=(1.0, 0.0), goal_xy=(1.1, 0.0))  # in the disc, at rest
    far = Episode(robot_xy_yaw=(0.0, 0.0, 0.0), load_xy=(1.0, 0.0), goal_xy=(1.0, 3.0))
    task = NavLoadTask(end_at_rest=True, rewards={"rest_at_goal": term(2.0, sigma_m=0.2)})
    env = factory(task=task, num_envs=2, episodes=[near, far, far])
    for _ in range(8):  # 1 s at rest is about 3 planner steps of one swing (0.3 s)
        _, reward, terminated, truncated, info = env.step(np.zeros((2, 17)))
        if terminated.any():
            break
    assert list(terminated) == [True, False] and not truncated.any()
    assert info["at_rest"][0] and info["entered"][0]
    d = info["load_goal_dist"][0]
    np.testing.assert_allclose(info["reward_terms"]["rest_at_goal"], [2.0 * np.exp(-(d / 0.2) ** 2), 0.0])
    assert 0.05 < d < 0.15
    with pytest.raises(ValidationError, match="set end_at_rest: true"):
        NavLoadTask(rewards={"rest_at_goal": term(1.0, sigma_m=0.2)})


def test_an_end_at_rest_env_resumes_exactly_from_its_state(factory):
    """The attempt measures that end an end_at_rest episode are part of the env's state, so a planner job resumed
    from a checkpoint ends its episodes where the one run straight through does."""
    from hilma.spec.reward import term
    from hilma.spec.tasks.navload import NavLoadTask

    # the robot 3 m behind the load: the load rests in the disc from the start and ends the episode after 1 s
    near = Episode(robot_xy_yaw=(-2.0, 0.0, 0.0), load_xy=(1.0, 0.0), goal_xy=(1.1, 0.0))
    task = NavLoadTask(end_at_rest=True, rewards={"rest_at_goal": term(2.0, sigma_m=0.2),
                                                 "approach_load": term(1.0, sigma_per_m=1.0)})
    actions = np.random.default_rng(0).uniform(-1, 1, (8, 2, 17))

    def run(env, steps):
        out = []
        for a in steps:
            _, reward, terminated, _, info = env.step(a)
            out.append((reward.copy(), terminated.copy(), info["final_dist"].copy()))
        return out

    straight = factory(task=task, num_envs=2, episodes=[near])
    run(straight, actions[:2])
    saved = straight.state_dict()
    tail = run(straight, actions[2:])
    resumed = factory(task=task, num_envs=2, episodes=[near])  # at its start: no time at rest yet
    resumed.load_state_dict(saved)
    again = run(resumed, actions[2:])
    assert any(t.any() for _, t, _ in tail)  # some episode ended at rest in the part compared
    for (r1, t1, d1), (r2, t2, d2) in zip(tail, again):
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(d1, d2)
