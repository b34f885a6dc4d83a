"""The spec language: paper defaults, round trips, extends/--set, hashing, every shipped file validates."""

from __future__ import annotations

import pytest
import yaml

from conftest import ROOT, SPECS
from hilma.errors import HilmaUserError
from hilma.spec.experiment import Experiment
from hilma.spec.algorithm import DroQSpec, PPOSpec, RLPDSpec
from hilma.spec.catalog import load_experiment, load_runner, load_suite
from hilma.spec.experiment import ControllerStage
from hilma.spec.gait import GaitSpec
from hilma.spec.hashing import spec_hash
from hilma.spec.load import load_spec
from hilma.spec.observation import ObservationSpec
from hilma.spec.sensors import DepthCameraSpec
from hilma.spec.randomization import TaskRandomization
from hilma.spec.residual import ResidualSpec
from hilma.spec.tasks.locomotion import LocomotionTask
from hilma.spec.tasks.navload import NavLoadTask
from hilma.spec.tasks.stepostone import StepOStoneTask


def test_defaults_are_the_papers_values():
    r = ResidualSpec()
    assert (r.p0_x.low, r.p0_x.high, r.p0_y.low, r.p0_y.high) == (-0.07, 0.03, -0.1, 0.1)
    assert (r.p1_x.as_tuple(), r.p1_y.as_tuple(), r.p1_z.as_tuple()) == ((-0.035, 0.035), (-0.1, 0.1), (-0.05, 0.05))
    assert (r.p2_x.as_tuple(), r.p2_y.as_tuple()) == ((-0.03, 0.07), (-0.1, 0.1))
    g = GaitSpec()
    assert g.vx_m_s.as_tuple() == (-1, 1) and g.vy_m_s.as_tuple() == (-0.3, 0.3)
    assert g.yaw_rate_rad_s.as_tuple() == (-1, 1) and g.step_height_m == 0.10
    assert g.swing_period_s == g.period_s / 2
    assert LocomotionTask().episode_length_s == 80.0 and TaskRandomization().resample_interval_s == 10.0
    ppo = PPOSpec()
    assert ppo.actor_hidden == (128, 64, 32) and ppo.activation == "elu"
    assert ObservationSpec().history_steps == 4
    d = DroQSpec()
    assert d.actor_hidden == (128, 64) and d.actor_activations == ("relu", "tanh")
    assert d.critic_hidden == (256, 128) and d.critic_layer_norm
    rl = RLPDSpec()
    assert rl.offline_ratio == 0.7 and rl.online_steps == 1000
    assert (DepthCameraSpec().width, DepthCameraSpec().height) == (43, 29)
    w = StepOStoneTask().rewards
    assert (w["no_leg_contact"].weight, w["no_stepping"].weight) == (0.7, 0.3)
    assert set(NavLoadTask().rewards) == {"move_load", "close_load"}
    suite = load_suite("gazebo-like")
    assert suite.goals_relative_to_load_m == ((1, 0), (-1, 0), (0, 1), (0, -1)) and suite.attempts_per_goal == 2
    assert suite.robot_start_behind_load_m == 1.0 and suite.sim.timestep_s == 0.001
    assert suite.sim.timestep_s * suite.sim.substeps == pytest.approx(0.02)  # PD at 1 kHz, policy 50 Hz
    exp, _ = load_experiment(SPECS / "navload_rlpd.yaml")
    assert exp.stage("collect").transitions == 10_000


def test_every_shipped_yaml_validates():
    files = sorted((ROOT / "specs").rglob("*.yaml")) + sorted((ROOT / "runners").glob("*.yaml"))
    assert len(files) >= 6
    for path in files:
        if "suites" in path.parts:
            load_suite(str(path))
        elif "runners" in path.parts:
            load_runner(str(path))
        else:
            load_experiment(path)


def test_round_trip_through_yaml_and_json():
    exp, _ = load_experiment(SPECS / "navload_rlpd.yaml")
    again = Experiment.model_validate(yaml.safe_load(yaml.safe_dump(exp.model_dump(mode="json"))))
    assert again == exp and spec_hash(again) == spec_hash(exp)
    assert Experiment.model_validate_json(exp.model_dump_json()) == exp


def test_specs_are_frozen_and_strict():
    stage = ControllerStage(name="c")
    with pytest.raises(Exception):
        stage.name = "d"  # frozen
    with pytest.raises(Exception):
        ControllerStage(name="c", nonsense=1)


def test_hash_is_canonical_and_sensitive(write):
    a = write("a.yaml", "name: x\nseed: 1\nstages: [{name: s, kind: stand}]\n")
    b = write("b.yaml", "stages:\n  - kind: stand\n    name: s\n    duration_s: 2.0\nseed: 1\nname: x\n")
    ha, hb = spec_hash(load_spec(Experiment, a)), spec_hash(load_spec(Experiment, b))
    assert ha == hb  # key order and explicit defaults do not change the hash
    assert spec_hash(load_spec(Experiment, a, ["seed=2"])) != ha


def test_extends_deep_merges_and_set_overrides(write):
    write("base.yaml", "name: base\nseed: 3\nstages:\n  - {name: c, kind: train_controller,"
                       " budget: {num_envs: 64, iterations: 10}}\n")
    child = write("child.yaml", "extends: base.yaml\nname: child\nstages:\n  - {name: c, budget: {iterations: 20}}\n"
                                "  - {name: s, kind: stand}\n")
    exp = load_spec(Experiment, child, ["stages.c.algorithm.learning_rate=0.0003", "stages.1.num_envs=2"])
    c = exp.stage("c")
    assert exp.name == "child" and exp.seed == 3
    assert c.budget.num_envs == 64 and c.budget.iterations == 20  # merged, not replaced
    assert c.algorithm.learning_rate == 0.0003 and exp.stage("s").num_envs == 2


@pytest.mark.parametrize(
    "text, expected",
    [
        ("name: x\nstages: [{name: s, kind: stand, duration_s: .nan}]\n", "stages.s.duration_s"),
        ("name: x\nstages: [{name: s, kind: stand, num_envs: 0}]\n", "stages.s.num_envs"),
        ("name: x\nstages:\n  - name: c\n    kind: train_controller\n    task: {kind: locomotion}\n"
         "residual_bogus: 1\n", "residual_bogus"),
    ],
)
def test_bad_values_name_the_field(write, text, expected):
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, write("bad.yaml", text))
    assert expected in str(err.value) and "bad.yaml:" in str(err.value)


def test_partial_set_names_the_missing_field(write):
    # The file does not set gait.vy_m_s, so --set builds it from `low` alone: the error names `high`.
    path = write("p.yaml", "name: x\nstages:\n  - {name: s, kind: stand}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path, ["gait.vy_m_s.low=-0.2"])
    assert err.value.lines == ["--set: gait.vy_m_s.high: Field required"]


def test_planner_randomization_is_for_the_training_sim_only(write):
    path = write("rz.yaml", "name: x\nstages:\n  - {name: c, kind: train_controller}\n  - name: p\n"
                            "    kind: train_planner\n    controller: c\n    algorithm: {kind: droq}\n"
                            "    domain: gazebo-like\n    randomization: {dynamics: {enabled: true}}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert "stages.p" in err.value.lines[0] and "meets that domain's physics as it is" in err.value.lines[0]
    path = write("lat.yaml", "name: x\nstages:\n  - name: c\n    kind: train_controller\n"
                             "    randomization: {dynamics: {latency_s: [-0.01, 0.02]}}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert err.value.lines[0].startswith(f"{path}:5: stages.c.randomization.dynamics") and ">= 0" in err.value.lines[0]
    path = write("part.yaml", "name: x\nstages:\n  - {name: c, kind: train_controller}\n  - name: p\n"
                              "    kind: train_planner\n    controller: c\n    algorithm: {kind: droq}\n"
                              "    randomization: {dynamics: {latency_s: [0.0, 0.02]}}\n")
    with pytest.raises(HilmaUserError) as err:  # would switch on every default range: must choose
        load_spec(Experiment, path)
    assert "stages.p.randomization.dynamics.enabled: say true or false" in err.value.lines[0]
    path = write("long.yaml", "name: x\nstages:\n  - name: c\n    kind: train_controller\n"
                              "    randomization: {dynamics: {latency_s: [0.0, 0.05]}}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert "stages.c.randomization.dynamics.latency_s: at most one policy step (0.02 s" in err.value.lines[0]


def test_unordered_range_and_bad_reference(write):
    path = write("r.yaml", "name: x\ngait:\n  vx_m_s: [1.0, -1.0]\nstages:\n  - {name: s, kind: stand}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert err.value.lines == [f"{path}:3: gait.vx_m_s: range must have low <= high, got [1.0, -1.0]"]
    path = write("ref.yaml", "name: x\nstages:\n  - {name: s, kind: stand}\n  - {name: e, kind: evaluate,"
                             " policies: [s]}\n  - {name: f, kind: evaluate, policies: [nope]}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert err.value.lines[0].startswith(f"{path}:4: stages.e.policies: 's' is a stand stage")


def test_missing_kind_is_explained(write):
    path = write("k.yaml", "name: x\nstages:\n  - name: p\n    kind: train_planner\n    controller: c\n"
                           "    algorithm: {utd_ratio: 3}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    assert f"{path}:6: stages.p.algorithm: needs a `kind` field" in str(err.value)


def test_reward_overrides_merge_term_by_term_and_are_checked(write):
    task = NavLoadTask(rewards={"close_load": {"weight": 0.5}})
    assert task.rewards["close_load"].weight == 0.5 and task.rewards["close_load"].params == {"sigma_per_m": 1.0}
    assert task.rewards["move_load"] == NavLoadTask().rewards["move_load"]  # the other terms stay
    loco = LocomotionTask(rewards={"foot_tracking": {"params": {"sigma_per_m": 10.0}}})
    assert loco.rewards["foot_tracking"].weight == 2.0 and loco.rewards["foot_tracking"].params["sigma_per_m"] == 10
    assert LocomotionTask().model_dump() == LocomotionTask(rewards={}).model_dump()  # hashes of old specs hold
    path = write("t.yaml", "name: x\nstages:\n  - name: c\n    kind: train_controller\n    task:\n"
                           "      kind: locomotion\n      rewards:\n        foot_tracking: {weight: 1, params: {}}\n"
                           "        fly: {weight: 1}\n      terminations: {tilt: {max_deg: 3}}\n")
    with pytest.raises(HilmaUserError) as err:
        load_spec(Experiment, path)
    text = str(err.value)
    assert f"{path}:7: stages.c.task.rewards: fly: unknown reward term" in text
    assert f"{path}:10: stages.c.task.terminations: tilt: missing parameter(s) max_rad; tilt: unknown " \
           "parameter(s) max_deg (takes: max_rad); did you mean max_rad?" in text
