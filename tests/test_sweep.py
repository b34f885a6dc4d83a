"""Sweeps: the grid's shared jobs hash as the unswept spec's, the --sweep syntax, a seed sweep, a stage seed equal
to the inherited one, the aggregation over seeds, and a tiny real sweep run with its MLflow point runs."""

from __future__ import annotations

import json
import math

import pytest

from conftest import SPECS, hilma
from hilma.compile import compile_experiment
from hilma.compile.sweep import compile_spec, point_names
from hilma.errors import HilmaUserError
from hilma.eval.aggregate import PolicyJob, SweepEvaluation, aggregate, sweep_markdown, t975, t_interval
from hilma.spec.catalog import load_experiment
from hilma.spec.sweep import load_sweep, parse_sweep_arg
from hilma.store import ArtifactStore, JobResult

NAVLOAD = SPECS / "navload_rlpd.yaml"
SEEDS = "stages.rlpd_planner.seed=0,1,2"


def _unswept(overrides=()):
    exp, suites = load_experiment(NAVLOAD, list(overrides))
    return compile_experiment(exp, suites)


# ---------------------------------------------------------------- the grid


def test_shared_jobs_hash_as_the_unswept_specs():
    plain = _unswept()
    graph = compile_spec(NAVLOAD, [], [SEEDS])
    names = [j.name for j in graph.jobs]
    assert names == ["controller", "base_planner", "collect", "rlpd_planner[seed=0]", "rlpd_planner[seed=1]",
                     "rlpd_planner[seed=2]", "evaluate[seed=0]", "evaluate[seed=1]", "evaluate[seed=2]"]
    for shared in ("controller", "base_planner", "collect"):
        assert graph.job(shared).hash == plain.job(shared).hash
        assert graph.job(shared).points == ("seed=0", "seed=1", "seed=2")
    rlpd = [graph.job(f"rlpd_planner[seed={s}]") for s in range(3)]
    assert len({j.hash for j in rlpd}) == 3
    assert [j.spec.seed for j in rlpd] == [0, 1, 2] and all(j.needs == ("controller", "collect", "base_planner") for j in rlpd)
    # the point that is the shipped run IS the shipped run: its planner and its evaluation
    assert rlpd[0].hash == plain.job("rlpd_planner").hash
    assert graph.job("evaluate[seed=0]").hash == plain.job("evaluate").hash
    assert graph.job("evaluate[seed=1]").needs == ("base_planner", "rlpd_planner[seed=1]")
    assert graph.job("evaluate[seed=1]").input_names == ("base_planner", "rlpd_planner")  # ctx.inputs keys
    assert point_names(graph)["seed=2"] == ["controller", "base_planner", "collect", "rlpd_planner[seed=2]",
                                            "evaluate[seed=2]"]
    text = graph.describe()
    assert "sweep: 3 points over stages.rlpd_planner.seed=[0, 1, 2]; 9 jobs" in text
    assert "[collect] collect  hash 8eaca3dc9ed4  <- base_planner  (shared by all 3 points)" in text.replace(
        plain.job("collect").hash, "8eaca3dc9ed4")
    assert "(point seed=1)" in text
    graph.topological()  # dependency order holds


def test_two_axes_make_the_product_and_name_jobs_by_the_axes_they_depend_on():
    plain = _unswept()
    graph = compile_spec(NAVLOAD, [], [SEEDS, "stages.rlpd_planner.algorithm.bc_weight=0.4,1.0"])
    assert len(graph.sweep.points) == 6 and len(graph.jobs) == 3 + 6 + 6
    assert graph.job("rlpd_planner[seed=0,bc_weight=1.0]").hash == plain.job("rlpd_planner").hash
    assert graph.job("rlpd_planner[seed=2,bc_weight=0.4]").spec.stage.algorithm.bc_weight == 0.4
    assert graph.job("collect").points == graph.sweep.points


def test_a_stage_seed_equal_to_the_inherited_one_hashes_as_unset():
    plain = _unswept()
    same = _unswept(["stages.rlpd_planner.seed=0"])  # experiment seed 0
    assert same.job("rlpd_planner").hash == plain.job("rlpd_planner").hash
    assert "seed" not in same.job("rlpd_planner").spec.dump()["stage"]
    assert _unswept(["stages.rlpd_planner.seed=1"]).job("rlpd_planner").hash != plain.job("rlpd_planner").hash
    reseeded = _unswept(["seed=2"])
    inherited = _unswept(["seed=2", "stages.base_planner.seed=2"])
    assert [j.hash for j in inherited.jobs] == [j.hash for j in reseeded.jobs]
    assert inherited.job("base_planner").spec.seed == 2


def test_a_sweep_of_the_experiments_seed_changes_every_job():
    graph = compile_spec(NAVLOAD, [], ["seed=0,1"])
    assert all(len(j.points) == 1 for j in graph.jobs) and len(graph.jobs) == 10
    assert graph.job("controller[seed=0]").hash == _unswept().job("controller").hash
    out = hilma("compile", NAVLOAD, "--sweep", "seed=0,1")
    assert out.returncode == 0, out.stderr
    notes = [line for line in out.stdout.splitlines() if line.startswith("sweep of seed")]
    assert notes == ["sweep of seed: every stage inherits the experiment's seed, so every job changes with it "
                     "(no job is shared between the 2 points)"]


# ---------------------------------------------------------------- syntax


def test_sweep_values_syntax():
    assert parse_sweep_arg("stages.a.seed=0,1,2") == ("stages.a.seed", [0, 1, 2])
    assert parse_sweep_arg("stages.a.algorithm.bc_weight = 0.4, 1.0") == ("stages.a.algorithm.bc_weight", [0.4, 1.0])
    assert parse_sweep_arg("stages.a.domain=gazebo-like,real-like") == ("stages.a.domain", ["gazebo-like", "real-like"])
    assert parse_sweep_arg("stages.a.hidden=[[256, 256], [512,512]]") == ("stages.a.hidden", [[256, 256], [512, 512]])
    assert parse_sweep_arg("stages.a.seed=[3]") == ("stages.a.seed", [3])
    assert parse_sweep_arg("stages.a.x=[{a: 1, b: 2}, {a: 3}]") == ("stages.a.x", [{"a": 1, "b": 2}, {"a": 3}])
    for bad, says in [("stages.a.seed", "expected PATH=VALUE"), ("stages.a.seed=1,,2", "empty value"),
                      ("stages.a.seed=", "empty value"), ("stages.a.hidden=[256, 256", "not valid YAML"),
                      ("stages.a.x={a: 1, b: 2}", "values are split at commas")]:
        with pytest.raises(HilmaUserError, match=says):
            parse_sweep_arg(bad)


def test_sweep_errors_are_one_line_each():
    cases = [("stages.rlpd_planner.algorithm.critic_hidden=[256,256]", "value 256 appears twice (a list value is "
              "written as a list of points: [[a, b]])"),
             ("stages.nope.seed=1,2", "--sweep: stages.nope.seed: no list item 'nope' in stages"),
             ("stages.rlpd_planner.seed=-1,1", "(sweep point seed=-1)"),
             ("stages.rlpd_planner.name=a,b", "not a stage, its name or its kind"),
             ("name=a,b", "name cannot be swept")]
    for arg, says in cases:
        with pytest.raises(HilmaUserError) as err:
            load_sweep(NAVLOAD, [], [arg])
        assert len(err.value.lines) == 1 and says in err.value.lines[0], (arg, err.value.lines)
    with pytest.raises(HilmaUserError, match="also swept"):
        load_sweep(NAVLOAD, ["stages.rlpd_planner.seed=3"], [SEEDS])
    with pytest.raises(HilmaUserError, match="given twice"):
        load_sweep(NAVLOAD, [], [SEEDS, SEEDS])


def test_list_values_through_the_cli():
    out = hilma("compile", NAVLOAD, "--sweep", "stages.rlpd_planner.algorithm.critic_hidden=[[256, 256], [512, 512]]",
                "--sweep", "stages.rlpd_planner.seed=0,1")
    assert out.returncode == 0, out.stderr
    assert "sweep: 4 points over stages.rlpd_planner.algorithm.critic_hidden=[[256,256], [512,512]] x " \
           "stages.rlpd_planner.seed=[0, 1]; 11 jobs" in out.stdout
    assert "[rlpd_planner[critic_hidden=[512,512],seed=1]] train_planner" in out.stdout
    assert "q0: 37 -> 512 -> 512 -> 1" in out.stdout and "q0: 37 -> 256 -> 256 -> 1" in out.stdout
    js = json.loads(hilma("compile", NAVLOAD, "--json", "--sweep", SEEDS).stdout)
    assert js["sweep"]["jobs"]["collect"]["points"] == ["seed=0", "seed=1", "seed=2"]
    assert js["sweep"]["jobs"]["rlpd_planner[seed=1]"] == {"stage": "rlpd_planner", "points": ["seed=1"],
                                                           "variant": {"seed": 1}}


def test_a_sweep_section_and_flags_that_replace_its_axes(write):
    spec = write("sweep.yaml", f"extends: {NAVLOAD}\nsweep:\n  stages.rlpd_planner.seed: [0, 1, 2]\n"
                 "  stages.rlpd_planner.algorithm.bc_weight: [0.4, -1.0]\n")
    with pytest.raises(HilmaUserError) as err:  # a point's error names the section's line
        load_sweep(spec)
    assert err.value.lines == [f"{spec}:4: stages.rlpd_planner.algorithm.bc_weight: Input should be greater than or equal "
                               "to 0 (sweep point seed=0,bc_weight=-1.0)"]
    out = hilma("validate", spec)
    assert out.returncode == 2 and "sweep point seed=0,bc_weight=-1.0" in out.stderr
    graph = compile_spec(spec, [], ["stages.rlpd_planner.algorithm.bc_weight=0.4,2.5"])
    assert graph.sweep.points[-1] == "seed=2,bc_weight=2.5" and len(graph.jobs) == 15
    assert graph.resolved["sweep"] == {"stages.rlpd_planner.seed": [0, 1, 2],
                                       "stages.rlpd_planner.algorithm.bc_weight": [0.4, 2.5]}
    assert [j.hash for j in compile_spec(NAVLOAD).jobs] == [j.hash for j in _unswept().jobs]  # no sweep: as before


def test_rerun_of_a_stage_reruns_its_every_point(tmp_path):
    from hilma.run.scheduler import plan

    graph = compile_spec(NAVLOAD, [], [SEEDS])
    store = ArtifactStore(tmp_path)
    for j in graph.jobs:
        store.job_dir(j.hash).mkdir(parents=True)
        (store.job_dir(j.hash) / "result.json").write_text(json.dumps(
            {"job": j.name, "kind": j.kind, "hash": j.hash, "status": "completed"}))
    _, to_run, _ = plan(list(graph.jobs), store, rerun=("rlpd_planner",))
    assert [j.name for j in to_run] == [f"{s}[seed={k}]" for s in ("rlpd_planner", "evaluate") for k in range(3)]
    _, to_run, _ = plan(list(graph.jobs), store, rerun=("rlpd_planner[seed=1]",))
    assert [j.name for j in to_run] == ["rlpd_planner[seed=1]", "evaluate[seed=1]"]


# ---------------------------------------------------------------- aggregation


def test_t_interval_on_fixed_numbers():
    # by hand: mean 0.625; s = sqrt((0.125^2 + 0 + 0.125^2) / 2) = 0.125; s / sqrt(3) = 0.0721688;
    # t(0.975, 2) = 4.302653; half width 0.310517 -> [0.314483, 0.935517]
    iv = t_interval([0.5, 0.625, 0.75])
    assert iv.mean == pytest.approx(0.625) and iv.std == pytest.approx(0.125) and iv.n == 3
    assert (iv.low, iv.high) == (pytest.approx(0.314483, abs=1e-6), pytest.approx(0.935517, abs=1e-6))
    clipped = t_interval([1.0, 0.875, 0.75])  # 0.875 +- 0.310517: the top is clipped to 100%
    assert clipped.low == pytest.approx(0.564483, abs=1e-6) and clipped.high == 1.0
    two = t_interval([0.5, 1.0], clip=None)  # t(0.975, 1) = 12.706: 0.75 +- 12.706 * 0.353553 / sqrt(2)
    assert two.low == pytest.approx(0.75 - 3.176551, abs=1e-6)
    one = t_interval([0.5])
    assert one.low is None and one.high is None and one.mean == 0.5
    assert t975(2) == pytest.approx(4.302653, abs=1e-6) and t975(100) == pytest.approx(1.983972, abs=1e-5)


def _row(policy, domain, rate, attempts=8, **extra):
    k = round(rate * attempts)
    return {"policy": policy, "domain": domain, "success_rate": rate, "attempts": attempts,
            "success_rate_successes": k, "success_rate_ci_low": 0.1, "success_rate_ci_high": 0.9,
            "success_rate_r30cm": rate / 2, "avg_time_s": 10.0, **extra}


def test_aggregation_counts_a_shared_policy_once_and_each_seed_once():
    rates = [0.5, 0.625, 0.75]
    evals = [SweepEvaluation({"results": [_row("base_planner", "gazebo-like", 0.875),
                                          _row("rlpd_planner", "gazebo-like", r)]},
                             {"base_planner": PolicyJob("base_planner"),
                              "rlpd_planner": PolicyJob(f"rlpd_planner[seed={s}]", (("seed", s),))})
             for s, r in enumerate(rates)]
    methods = aggregate(evals, ["seed"])
    assert [(m.method, len(m.runs)) for m in methods] == [("base_planner", 1), ("rlpd_planner", 3)]
    rlpd = methods[1]
    assert [r.seed for r in rlpd.runs] == ["seed=0", "seed=1", "seed=2"] and rlpd.attempts == 24
    assert rlpd.stats["success_rate"].low == pytest.approx(0.314483, abs=1e-6)
    assert rlpd.stats["success_rate_r30cm"].mean == pytest.approx(0.3125)
    md = sweep_markdown(methods)
    assert "| rlpd_planner | gazebo-like | **mean of 3** | **62.5%** | 31.4-93.6% (t, n=3) | 24 | 31.2% |" in md
    assert "| rlpd_planner | gazebo-like | seed=1 | 62.5% | 10.0-90.0% (Wilson) | 8 | 31.2% |" in md
    assert md.count("| base_planner |") == 1
    # a non-seed axis makes methods of its own, each aggregated over its seeds
    evals = [SweepEvaluation({"results": [_row("rlpd_planner", "train", 0.5 + 0.1 * s + 0.3 * b)]},
                             {"rlpd_planner": PolicyJob(f"p{s}{b}", (("seed", s), ("bc_weight", [0.4, 1.0][b])))})
             for s in range(3) for b in range(2)]
    methods = aggregate(evals, ["seed"])
    assert [(m.method, len(m.runs)) for m in methods] == [("rlpd_planner[bc_weight=0.4]", 3),
                                                          ("rlpd_planner[bc_weight=1.0]", 3)]
    assert methods[1].stats["success_rate"].mean == pytest.approx(0.9)


def test_sweep_report_of_a_compiled_sweep():
    from hilma.run.sweep import point_metrics, sweep_report

    graph = compile_spec(NAVLOAD, [], [SEEDS])
    results = {}
    for j in graph.jobs:
        extra = {}
        if j.kind == "evaluate":
            s = j.variant[0][1]
            extra = {"results": [_row("base_planner", "gazebo-like", 0.875),
                                 _row("rlpd_planner", "gazebo-like", [0.5, 0.625, 0.75][s])]}
        results[j.name] = JobResult(job=j.name, kind=j.kind, hash=j.hash, status="completed", summary="done", **extra)
    text, methods = sweep_report(graph, results)
    assert "# Sweep of navload_rlpd: 3 points over stages.rlpd_planner.seed=[0, 1, 2]" in text
    assert f"Shared by every point: controller ({graph.job('controller').hash})" in text
    assert "| seed=1 | rlpd_planner[seed=1] |" in text
    assert "**mean of 3** | **62.5%** | 31.4-93.6% (t, n=3)" in text
    assert [m["method"] for m in methods] == ["base_planner", "rlpd_planner"]
    metrics = point_metrics(graph, results, "seed=2")
    assert metrics["eval/rlpd_planner/gazebo-like/success_rate"] == 0.75
    assert math.isclose(metrics["eval/base_planner/gazebo-like/success_rate"], 0.875)


# ---------------------------------------------------------------- a real sweep


def test_tiny_sweep_runs_end_to_end_with_a_child_run_per_point(tmp_path):
    from hilma.tracking import client, default_tracking_uri

    art = tmp_path / "art"
    out = hilma("run", SPECS / "stand.yaml", "--smoke", "--sweep", "stages.stand.duration_s=0.2,0.3",
                "--artifacts", art)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "[run] stand[duration_s=0.2] (stand) scheduled" in out.stdout
    assert "# Sweep of stand: 2 points over stages.stand.duration_s=[0.2, 0.3]" in out.stdout
    report = (art / "experiments" / "stand" / "sweep.md").read_text()
    assert "| duration_s=0.3 | stand[duration_s=0.3] |" in report
    graph = compile_spec(SPECS / "stand.yaml", [], ["stages.stand.duration_s=0.2,0.3"], smoke=True)
    for j in graph.jobs:
        assert ArtifactStore(art).result(j.hash) is not None

    c = client(default_tracking_uri(art))
    runs = c.search_runs([c.get_experiment_by_name("stand").experiment_id])
    parent = [r for r in runs if r.data.tags.get("hilma.job_kind") == "experiment"]
    assert len(parent) == 1 and parent[0].data.tags["hilma.sweep"] == "stages.stand.duration_s"
    points = {r.data.tags["hilma.sweep_point"]: r for r in runs if r.data.tags.get("hilma.job_kind") == "sweep_point"}
    assert sorted(points) == ["duration_s=0.2", "duration_s=0.3"]
    for label, run in points.items():
        assert run.data.tags["mlflow.parentRunId"] == parent[0].info.run_id and run.info.status == "FINISHED"
        assert run.data.params["sweep.stages.stand.duration_s"] == label.split("=")[1]
        assert "stand/trunk_height_m" in run.data.metrics
        jobs = [r for r in runs if r.data.tags.get("hilma.job_kind") == "stand"
                and r.data.tags.get("hilma.sweep_point") == label]
        assert len(jobs) == 1 and jobs[0].data.tags["mlflow.parentRunId"] == run.info.run_id

    again = hilma("run", SPECS / "stand.yaml", "--smoke", "--sweep", "stages.stand.duration_s=0.2,0.3",
                  "--artifacts", art)  # every job cached: the report is written again
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("[cache] stand[duration_s=") == 2 and "# Sweep of stand" in again.stdout
