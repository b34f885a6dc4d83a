"""One MLflow scheme for every command, read back from real sqlite stores through MlflowClient: an evaluation is
one child run per (policy, suite) under whatever evaluated it (`hilma eval`'s run, an evaluate job's run), with
the same metric and param names from both paths; cached and shipped jobs appear as runs, once per store."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from conftest import SPECS, hilma
from hilma import tracking
from hilma.tracking import default_tracking_uri

# What every NavLoad evaluation run has, whichever path logged it (hilma/eval/navload.py summarize).
NAVLOAD_METRICS = {"success_rate", "success_rate_ci_low", "success_rate_ci_high", "success_rate_successes",
                   "attempts", "avg_time_s", "success_rate_r30cm", "success_rate_r30cm_ci_low",
                   "success_rate_r15cm", "final_dist_median_m", "final_dist_p90_m", "path_len_mean_m", "falls"}
PARAMS = set(tracking.EVALUATION_PARAMS)
POLICIES = ("pretrained:navload_base", "pretrained:navload_rlpd")


def _shipped_hashes() -> tuple[str, str]:
    """The shipped planners' job hashes, read from their result.json (they change whenever a planner is reshipped)."""
    from hilma.store import pretrained_dir, read_result

    return tuple(read_result(pretrained_dir(p.removeprefix("pretrained:"))).hash for p in POLICIES)


def _client(art: Path):
    from mlflow.tracking import MlflowClient

    return MlflowClient(default_tracking_uri(art))


def _children(c, run_id: str) -> list:
    exp = c.get_run(run_id).info.experiment_id
    return c.search_runs([exp], f"tags.`mlflow.parentRunId` = '{run_id}'", order_by=["attributes.start_time ASC"])


@pytest.fixture(scope="module")
def hilma_eval(tmp_path_factory):
    """`hilma eval` of the two shipped planners on the smoke gazebo-like suite, into a fresh store."""
    art = tmp_path_factory.mktemp("eval_store")
    args = ["eval", "--suite", "gazebo-like", "--smoke", "--artifacts", art, "--json"]
    for p in POLICIES:
        args += ["--policy", p]
    out = hilma(*args)
    assert out.returncode == 0, out.stderr[-3000:]
    return art, json.loads(out.stdout)


def test_hilma_eval_logs_one_child_run_per_policy_with_the_same_keys(hilma_eval):
    art, data = hilma_eval
    c = _client(art)
    parent = c.get_run(data["mlflow_run_id"])
    assert parent.data.tags[tracking.KIND_TAG] == "eval" and parent.info.status == "FINISHED"
    assert parent.info.run_name == f"eval {', '.join(POLICIES)} on gazebo-like"
    assert not parent.data.metrics  # the numbers are on the children, one scheme
    kids = _children(c, parent.info.run_id)
    assert [k.data.params["method"] for k in kids] == list(POLICIES)
    assert [k.info.run_name for k in kids] == [f"eval {p} on gazebo-like" for p in POLICIES]
    assert [r["mlflow_run_id"] for r in data["results"]] == [k.info.run_id for k in kids]
    base, rlpd = kids
    for k in kids:
        assert k.data.tags[tracking.KIND_TAG] == tracking.EVALUATION and k.info.status == "FINISHED"
        assert k.data.tags["mlflow.parentRunId"] == parent.info.run_id
        assert NAVLOAD_METRICS <= set(k.data.metrics) and PARAMS <= set(k.data.params)
        assert k.data.params["suite"] == k.data.params["domain"] == "gazebo-like"
        assert k.data.params["policy_kind"] == "train_planner" and k.data.params["seed"] == "0"
        assert "result.json" in {a.path for a in c.list_artifacts(k.info.run_id)}
    assert set(base.data.metrics) == set(rlpd.data.metrics) and set(base.data.params) == set(rlpd.data.params)
    assert (base.data.params["algorithm"], rlpd.data.params["algorithm"]) == ("droq", "rlpd")
    assert (base.data.params["policy_hash"], rlpd.data.params["policy_hash"]) == _shipped_hashes()
    for k, r in zip(kids, data["results"]):  # the values are the result's (no success: avg_time_s is NaN)
        assert k.data.metrics["success_rate"] == r["success_rate"] and k.data.metrics["attempts"] == r["attempts"]
        assert (math.isnan(k.data.metrics["avg_time_s"]) if r["avg_time_s"] is None
                else k.data.metrics["avg_time_s"] == pytest.approx(r["avg_time_s"]))
    exp = c.get_experiment(parent.info.experiment_id)
    assert exp.tags[tracking.EXPERIMENT_KIND_TAG] == tracking.EXPERIMENT_KIND  # MLflow's "Machine learning" kind


def test_the_evaluate_job_logs_the_same_scheme_as_hilma_eval(hilma_eval, tmp_path):
    """An evaluate job (the body `hilma run` runs) of the same two planners: child runs of the job's run with the
    metric keys and param names of `hilma eval`'s, one per (policy, domain)."""
    from hilma.compile import compile_experiment
    from hilma.run.context import JobContext
    from hilma.run.jobs.navload import run_evaluate_job
    from hilma.spec.catalog import load_experiment
    from hilma.store import pretrained_dir, read_result

    exp, suites = load_experiment(SPECS / "navload_rlpd.yaml", ["stages.evaluate.domains=[train, gazebo-like]",
                                                                       "stages.evaluate.policy_domains={}"])
    job = compile_experiment(exp, suites, smoke=True).job("evaluate")
    art = tmp_path / "art"
    uri = default_tracking_uri(art)
    run = tracking.Run.create(uri, "navload_rlpd", art, "evaluate", {tracking.KIND_TAG: "job"})
    inputs = {"base_planner": read_result(pretrained_dir("navload_base")),
              "rlpd_planner": read_result(pretrained_dir("navload_rlpd"))}
    ctx = JobContext(job=job, dir=art / "jobs" / job.hash, inputs=inputs, run=run)
    ctx.dir.mkdir(parents=True)
    out = run_evaluate_job(ctx)
    run.end()
    c = _client(art)
    kids = _children(c, run.run_id)
    assert [(k.data.params["method"], k.data.params["domain"]) for k in kids] == [
        ("base_planner", "train"), ("base_planner", "gazebo-like"), ("rlpd_planner", "train"),
        ("rlpd_planner", "gazebo-like")]
    assert [k.info.run_name for k in kids][:2] == ["eval base_planner on train", "eval base_planner on gazebo-like"]
    assert {k.data.params["suite"] for k in kids} == {"gazebo-like"}  # the training sim runs gazebo-like's protocol
    assert not c.get_run(run.run_id).data.metrics  # no `eval/POLICY/DOMAIN/KEY` on the job's run any more
    other = _children(_client(hilma_eval[0]), hilma_eval[1]["mlflow_run_id"])
    keys, names = {frozenset(k.data.metrics) for k in kids + other}, {frozenset(k.data.params) for k in kids + other}
    assert len(keys) == 1 and len(names) == 1, (keys, names)
    assert {k.data.params["policy_hash"] for k in kids} == set(_shipped_hashes())
    assert "plots" in {a.path for a in c.list_artifacts(kids[0].info.run_id)}
    assert [r["identity"]["method"] for r in out["results"]] == ["base_planner"] * 2 + ["rlpd_planner"] * 2
    # the job evaluating again (a resumed attempt) replaces its evaluations instead of adding to them
    again = tracking.Run(uri, run.run_id)
    ctx = JobContext(job=job, dir=ctx.dir, inputs=inputs, run=again)
    ctx.log_evaluation({"success_rate": 0.5, "attempts": 2}, out["results"][0]["identity"], suite="gazebo-like",
                       domain="train")
    kids = _children(c, run.run_id)
    replaced = [k.data.metrics["success_rate"] for k in kids
                if (k.data.params["method"], k.data.params["domain"]) == ("base_planner", "train")]
    assert len(kids) == 4 and replaced == [0.5]


def test_a_run_of_cached_shipped_jobs_logs_them_once_per_store(tmp_path):
    """`hilma run` of the shipped controller's spec: every job cached (no Ray, no training); the shipped job is a
    child run tagged hilma.cached with its folder, its summary numbers (go1_trot ships no metrics.json, said in
    hilma.curve), and its controller-tracking evaluation as a child run of its own; the parent's params are keyed
    by stage name. A second run logs nothing twice."""
    art = tmp_path / "art"
    out = hilma("run", SPECS / "controller" / "go1_trot.yaml", "--artifacts", art)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "[cache] controller: logged as MLflow run" in out.stdout
    c = _client(art)
    exp = c.get_experiment_by_name("go1_trot")
    runs = c.search_runs([exp.experiment_id])
    parent = [r for r in runs if r.data.tags.get(tracking.KIND_TAG) == "experiment"]
    cached = [r for r in runs if r.data.tags.get(tracking.CACHED_TAG) == "true"]
    assert len(parent) == 1 and len(cached) == 1
    parent, run = parent[0], cached[0]
    assert parent.data.params["stages.controller.kind"] == "train_controller"
    assert not any(k.startswith("stages.0.") for k in parent.data.params)
    assert run.data.tags["mlflow.parentRunId"] == parent.info.run_id and run.info.status == "FINISHED"
    assert run.info.run_name == "controller s0 @0f093d (pretrained:go1_trot)"
    assert run.data.tags["hilma.pretrained"] == "go1_trot" and run.data.tags["hilma.spec_hash"] == "0f093d17fde1"
    assert Path(run.data.tags["hilma.job_dir"]).name == "go1_trot"
    assert run.data.tags["hilma.curve"].startswith("none: this folder has no metrics.json")
    assert run.data.metrics["iterations"] == 5000 and "Train/mean_reward" in run.data.metrics
    assert run.data.params["stage.name"] == "controller"
    (ev,) = _children(c, run.info.run_id)
    assert ev.info.run_name == "eval controller on controller-tracking"
    assert ev.data.tags[tracking.KIND_TAG] == tracking.EVALUATION and PARAMS <= set(ev.data.params)
    assert {"ee_rms_m", "ee_rms_stance_m", "vx_rmse", "vy_rmse", "yaw_rate_rmse", "falls"} <= set(ev.data.metrics)
    assert ev.data.metrics["ee_rms_m"] == pytest.approx(0.02862730828917702)

    again = hilma("run", SPECS / "controller" / "go1_trot.yaml", "--artifacts", art)
    assert again.returncode == 0 and "logged as MLflow run" not in again.stdout
    runs = c.search_runs([exp.experiment_id])
    assert len([r for r in runs if r.data.tags.get(tracking.CACHED_TAG) == "true"]) == 1
    assert len([r for r in runs if r.data.tags.get(tracking.KIND_TAG) == tracking.EVALUATION]) == 1
    assert len([r for r in runs if r.data.tags.get(tracking.KIND_TAG) == "experiment"]) == 2
    second = [r for r in runs if r.data.tags.get(tracking.KIND_TAG) == "experiment" and r.info.run_id !=
              parent.info.run_id][0]
    assert second.data.tags["hilma.cached_runs"] == f"controller={run.info.run_id}"


def test_ui_links_open_the_runs_views(hilma_eval):
    from hilma.ui_links import common_links

    art, data = hilma_eval
    links = dict(common_links(default_tracking_uri(art), "http://127.0.0.1:5000"))
    assert all("workflowType=machine_learning" in url for url in links.values())
    compare = [url for q, url in links.items() if q.startswith(f"Compare {', '.join(POLICIES)}")]
    assert len(compare) == 1 and "/#/compare-runs?runs=" in compare[0]
    assert all(r["mlflow_run_id"] in compare[0] for r in data["results"])
    (best,) = [url for q, url in links.items() if q.startswith("hilma-eval: which policy does best")]
    assert best.endswith("/runs?workflowType=machine_learning&viewStateShareKey=hilma-evaluations")
    # the saved view the link opens: an experiment tag as MLflow's "Share" button writes one
    c = _client(art)
    exp = c.get_experiment_by_name("hilma-eval")
    view = json.loads(exp.tags["mlflow.sharedViewState.hilma-evaluations"])
    assert view["searchFilter"] == "tags.`hilma.kind` = 'evaluation'" and view["orderByKey"] == "metrics.`success_rate`"
    assert view["selectedColumns"][:3] == ["params.`method`", "params.`domain`", "metrics.`success_rate`"]
    assert set(view["selectedColumns"]) >= {f"metrics.`{k}`" for k in ("success_rate_ci_low", "avg_time_s", "falls")}


def test_flatten_keys_stages_by_name():
    spec = {"stages": [{"name": "base_planner", "task": {"kind": "navload"}}, {"name": "collect", "n": 3}],
            "xs": [{"a": 1}, {"a": 2}]}
    assert tracking.flatten(spec) == {"stages.base_planner.name": "base_planner",
                                      "stages.base_planner.task.kind": "navload", "stages.collect.name": "collect",
                                      "stages.collect.n": "3", "xs.0.a": "1", "xs.1.a": "2"}
