"""The whole NavLoad graph end to end with smoke budgets: real controller PPO, DroQ, collection, RLPD, Table I."""

from __future__ import annotations

import json

from conftest import SPECS, hilma
from hilma.tracking import default_tracking_uri


def test_navload_rlpd_smoke_run(tmp_path):
    from mlflow.tracking import MlflowClient

    art = tmp_path / "art"
    out = hilma("run", SPECS / "navload_rlpd.yaml", "--smoke", "--artifacts", art, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| base_planner |" in out.stdout and "| rlpd_planner |" in out.stdout
    graph = json.loads((art / "experiments" / "navload_rlpd" / "graph.json").read_text())
    jobs = {j["name"]: j["hash"] for j in graph["jobs"]}
    evaluate = art / "jobs" / jobs["evaluate"]
    table = (evaluate / "table.csv").read_text().splitlines()
    assert table[0] == ("method,train_success,train_avg_time_s,gazebo-like_success,gazebo-like_avg_time_s,"
                        "gazebo-like-24_success,gazebo-like-24_avg_time_s,gazebo-like-wide_success,"
                        "gazebo-like-wide_avg_time_s,real-like_success,real-like_avg_time_s")
    assert [row.split(",")[0] for row in table[1:]] == ["base_planner", "rlpd_planner"]
    assert (evaluate / "plots" / "rlpd_planner_real-like.png").stat().st_size > 1000
    assert not (evaluate / "plots" / "rlpd_planner_gazebo-like.png").exists()  # RLPD: its target domain only
    assert (art / "experiments" / "navload_rlpd" / "table.md").read_text().startswith("| method |")
    prior = art / "jobs" / jobs["collect"] / "prior_data.pt"
    assert prior.exists()
    rlpd = json.loads((art / "jobs" / jobs["rlpd_planner"] / "result.json").read_text())
    assert rlpd["domain"] == "real-like" and rlpd["planner_steps"] == 48

    client = MlflowClient(default_tracking_uri(art))
    exp = client.get_experiment_by_name("navload_rlpd")
    runs = client.search_runs([exp.experiment_id])
    kinds = sorted(r.data.tags["hilma.job_kind"] for r in runs if r.data.tags["hilma.kind"] != "evaluation")
    assert kinds == ["collect", "evaluate", "experiment", "train_controller", "train_planner", "train_planner"]
    # the evaluate job's evaluations: one child run per (policy, domain), the same keys for both planners
    evaluate = [r for r in runs if r.data.tags.get("hilma.job_kind") == "evaluate"][0]
    evals = [r for r in runs if r.data.tags["hilma.kind"] == "evaluation"
             and r.data.tags["mlflow.parentRunId"] == evaluate.info.run_id]
    assert sorted((r.data.params["method"], r.data.params["domain"]) for r in evals) == sorted(
        [("base_planner", d) for d in ("train", "gazebo-like", "gazebo-like-24", "gazebo-like-wide", "real-like")]
        + [("rlpd_planner", "real-like")])
    assert len({frozenset(r.data.metrics) for r in evals}) == 1 and "success_rate" in evals[0].data.metrics

    ev = hilma("eval", "--suite", "gazebo-like", "--artifacts", art, "--smoke", "--json")
    assert ev.returncode == 0, ev.stderr[-2000:]
    data = json.loads(ev.stdout)
    assert [r["policy"] for r in data["results"]] == ["base_planner", "rlpd_planner"]
    run = client.get_run(data["mlflow_run_id"])  # the evaluation is logged too, one child run per planner
    assert run.data.tags["hilma.suite"] == "gazebo-like"
    kids = [client.get_run(r["mlflow_run_id"]) for r in data["results"]]
    assert [k.data.params["method"] for k in kids] == ["base_planner", "rlpd_planner"]
    assert all(k.data.tags["mlflow.parentRunId"] == run.info.run_id for k in kids)
    assert set(kids[0].data.metrics) == set(evals[0].data.metrics)  # hilma eval's keys are the evaluate job's
