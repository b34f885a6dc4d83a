"""The compiler: navload_rlpd's DAG, hashes per job, env/learner graphs, --json, smoke hashing."""

from __future__ import annotations

import json

from conftest import SPECS, hilma
from hilma.compile import compile_experiment
from hilma.spec.catalog import load_experiment


def _graph(name="navload_rlpd.yaml", overrides=None, smoke=False):
    exp, suites = load_experiment(SPECS / name, overrides or [])
    return compile_experiment(exp, suites, smoke=smoke)


def test_navload_rlpd_dag():
    g = _graph()
    assert [(j.name, j.kind, j.needs) for j in g.jobs] == [
        ("controller", "train_controller", ()),
        ("base_planner", "train_planner", ("controller",)),
        ("collect", "collect", ("base_planner",)),
        ("rlpd_planner", "train_planner", ("controller", "collect", "base_planner")),  # base: its init_actor
        ("evaluate", "evaluate", ("base_planner", "rlpd_planner")),
    ]
    assert len({j.hash for j in g.jobs}) == 5
    rlpd = g.job("rlpd_planner")
    assert rlpd.env.physics["timestep_s"] == 0.001 and rlpd.env.physics["cone"] == "elliptic"
    assert g.job("base_planner").env.physics["timestep_s"] == 0.005
    assert rlpd.learner.networks["actor"]["layers"] == [20, 128, 64, 34]  # obs 20 (robot-frame features)
    assert rlpd.learner.networks["q0"]["layers"] == [37, 256, 128, 1]


def test_controller_graph_matches_paper_network():
    g = _graph("controller/go1_trot.yaml")
    c = g.job("controller")
    # 5 x (rpy 3 + ang vel 3 + q 12 + dq 12) + 4 x 12 actions + phase 2 + 14 Bezier + 3 command
    assert c.env.observation["actor"]["size"] == 150 + 48 + 2 + 17
    assert c.learner.networks["actor"]["layers"] == [217, 128, 64, 32, 12]
    assert c.learner.networks["actor"]["activations"] == ["elu"] * 3


def test_hashes_follow_inputs_and_smoke():
    base = _graph()
    changed = _graph(overrides=["stages.controller.algorithm.learning_rate=0.0005"])
    # a change upstream changes every downstream hash
    assert all(a.hash != b.hash for a, b in zip(base.jobs, changed.jobs))
    planner_only = _graph(overrides=["stages.base_planner.algorithm.utd_ratio=10"])
    assert planner_only.job("controller").hash == base.job("controller").hash
    assert planner_only.job("base_planner").hash != base.job("base_planner").hash
    smoke = _graph(smoke=True)
    assert all(a.hash != b.hash for a, b in zip(base.jobs, smoke.jobs))
    assert smoke.job("controller").spec.stage.budget.iterations == 2
    # the same controller in its own spec and in navload_rlpd shares one hash (and so one cache entry)
    assert _graph("controller/go1_trot.yaml").job("controller").hash == base.job("controller").hash


def test_a_stage_seed_reseeds_that_job_and_what_depends_on_it():
    base = _graph()
    reseeded = _graph(overrides=["stages.base_planner.seed=1"])
    same = {j.name for a, j in zip(base.jobs, reseeded.jobs) if a.hash == j.hash}
    assert same == {"controller"}  # the controller stays cached; base planner, collect, RLPD, evaluate rerun
    assert reseeded.job("base_planner").spec.seed == 1 and reseeded.job("collect").spec.seed == 0
    assert "seed" not in base.job("base_planner").spec.dump()["stage"]  # unset: earlier hashes hold


def test_compile_json_cli():
    out = hilma("compile", SPECS / "navload_rlpd.yaml", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert [j["name"] for j in data["jobs"]] == ["controller", "base_planner", "collect", "rlpd_planner", "evaluate"]
    assert data["jobs"][3]["needs"] == ["controller", "collect", "base_planner"]
    assert all(len(j["hash"]) == 12 for j in data["jobs"])
    assert data["resolved"]["stages"][0]["algorithm"]["actor_hidden"] == [128, 64, 32]
    assert data["resolved"]["suites"]["gazebo-like"]["sim"]["cone"] == "elliptic"


def test_a_code_version_bump_misses_the_cache_of_that_kind_and_downstream(monkeypatch):
    from hilma.spec import hashing

    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml")
    before = {j.name: j.hash for j in compile_experiment(exp, suites).jobs}
    monkeypatch.setitem(hashing.CODE_VERSIONS, "collect", 2)
    after = {j.name: j.hash for j in compile_experiment(exp, suites).jobs}
    assert [n for n in before if before[n] != after[n]] == ["collect", "rlpd_planner", "evaluate"]
    assert compile_experiment(exp, suites).job("collect").spec.dump()["code_version"] == 2


def test_a_protocol_version_bump_misses_only_the_evaluations_of_that_suite_kind(monkeypatch):
    """A task's evaluation code has its own version (per suite kind): bumping Dribble's changes the hash of an
    evaluate job over Dribble suites and of no NavLoad job; a version of 1 is left out of the spec (old hashes)."""
    from hilma.spec import hashing

    dribble_exp, dribble_suites = load_experiment(SPECS / "dribble.yaml")
    navload_exp, navload_suites = load_experiment(SPECS / "navload_rlpd.yaml")
    evaluate = compile_experiment(dribble_exp, dribble_suites).job("evaluate")
    planner = compile_experiment(dribble_exp, dribble_suites).job("dribble_planner").hash
    assert evaluate.spec.protocol_versions == {"dribble_tracking": 4, "dribble_uturn": 4}
    navload = {j.name: j.hash for j in compile_experiment(navload_exp, navload_suites).jobs}
    assert "protocol_versions" not in compile_experiment(navload_exp, navload_suites).job("evaluate").spec.dump()
    monkeypatch.setitem(hashing.PROTOCOL_VERSIONS, "dribble_uturn", 5)
    bumped = compile_experiment(dribble_exp, dribble_suites)
    assert bumped.job("evaluate").hash != evaluate.hash
    assert bumped.job("dribble_planner").hash == planner
    assert {j.name: j.hash for j in compile_experiment(navload_exp, navload_suites).jobs} == navload
    monkeypatch.setitem(hashing.PROTOCOL_VERSIONS, "navload", 1)
    assert {j.name: j.hash for j in compile_experiment(navload_exp, navload_suites).jobs} == navload


def test_train_protocol_brings_its_suite_into_the_evaluate_job_only_when_set():
    exp, suites = load_experiment(SPECS / "table1.yaml")
    table1 = compile_experiment(exp, suites).job("table1")
    assert table1.spec.stage.train_protocol == "gazebo-like-24" and "gazebo-like-24" in table1.spec.suites
    plain = exp.model_copy(update={"stages": tuple(
        s.model_copy(update={"train_protocol": None}) if s.name == "table1" else s for s in exp.stages)})
    unset = compile_experiment(plain, suites).job("table1")
    assert unset.hash != table1.hash
    assert "train_protocol" not in json.dumps(unset.spec.stage.model_dump(mode="json"))  # old hashes unchanged
